# shellcheck shell=bash
# Sourced by tools/test and tools/demo: makes a fresh Debian/Ubuntu machine ready, idempotently,
# and prints nothing when everything is already in place.
#   - Debian packages (AVR toolchain, simavr, a C compiler, venv support)
#   - .venv at the repository root with mousepose installed editable (+ dev extras)
# After sourcing: $ROOT is the repository root and .venv/bin is first on PATH.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export ROOT

_log() { printf 'bootstrap: %s\n' "$*" >&2; }

_sudo() {
    if [ "$(id -u)" -eq 0 ]; then "$@"
    elif command -v sudo >/dev/null 2>&1; then sudo "$@"
    else _log "need root (or sudo) to install: $*"; return 1
    fi
}

# Debian packages the project needs. The firmware is built with Debian's avr-gcc through a
# local PlatformIO platform (PlatformIO's registry is not reachable everywhere) and run in simavr.
MOUSEPOSE_APT_PACKAGES=(
    gcc make pkg-config python3 python3-venv python3-dev
    gcc-avr binutils-avr avr-libc avrdude simavr libsimavr-dev
)

# One dpkg-query for all of them (not two processes a package): tools/pio sources this file
# too, and tools/wheel runs it once per firmware variant.
_apt_missing() {
    local line p installed=" "
    while read -r line; do
        [[ $line == *" install ok installed" ]] && installed+="${line%% *} "
    done < <(dpkg-query -W -f='${Package} ${Status}\n' "${MOUSEPOSE_APT_PACKAGES[@]}" 2>/dev/null)
    for p in "${MOUSEPOSE_APT_PACKAGES[@]}"; do
        [[ $installed == *" $p "* ]] || printf '%s\n' "$p"
    done
}

bootstrap_apt() {
    local missing
    mapfile -t missing < <(_apt_missing | sed '/^$/d')
    [ "${#missing[@]}" -eq 0 ] && return 0
    _log "installing Debian packages: ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    _sudo apt-get update -qq >/dev/null
    _sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
}

# The interpreter for .venv: $MOUSEPOSE_PYTHON if set, else the newest python3.X >= 3.10 on PATH
# with venv and ensurepip (a fresh Debian 12: /usr/bin/python3.11; Ubuntu 22.04 / ROS 2 Humble:
# 3.10; a pyenv shim comes first where one is on PATH). tools/test-pythons runs the host tests
# on the other supported Pythons.
_pick_python() {
    local c
    for c in "${MOUSEPOSE_PYTHON:-}" python3.13 python3.12 python3.11 python3.10 python3 /usr/bin/python3; do
        [ -n "$c" ] || continue
        command -v "$c" >/dev/null 2>&1 || continue
        "$c" -c 'import sys, venv, ensurepip; sys.exit(sys.version_info < (3, 10))' 2>/dev/null && { echo "$c"; return 0; }
    done
    return 1
}

bootstrap_venv() {
    local venv="$ROOT/.venv" stamp want py
    if [ ! -x "$venv/bin/python" ]; then
        py=$(_pick_python) || { _log "no Python >= 3.10 with venv found"; return 1; }
        _log "creating .venv with $py"
        "$py" -m venv "$venv"
    fi
    # Reinstall only when the dependency declaration or the C extension's source changed
    # (an editable install builds the extension once, at install).
    want=$(cat "$ROOT/pyproject.toml" "$ROOT"/host/mousepose/*/*.c | sha256sum | cut -c1-16)
    stamp="$venv/.mousepose-installed"
    if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
        _log "installing mousepose (editable) and its dependencies into .venv"
        local log="$venv/pip-install.log"
        if ! { "$venv/bin/python" -m pip install --disable-pip-version-check --upgrade pip &&
               "$venv/bin/python" -m pip install --disable-pip-version-check -e "$ROOT[dev]"; } \
                >"$log" 2>&1; then
            tail -n 30 "$log" >&2
            _log "pip install failed; full log: $log"
            return 1
        fi
        echo "$want" > "$stamp"
    fi
    export PATH="$venv/bin:$PATH"
    export VIRTUAL_ENV="$venv"
}

bootstrap_apt
bootstrap_venv
# Optional bootstrap steps of other parts (firmware toolchain, simulator harness), if present.
for _extra in "$ROOT"/tools/bootstrap.d/*.sh; do
    [ -e "$_extra" ] || continue
    # shellcheck disable=SC1090
    . "$_extra"
done
unset _extra
