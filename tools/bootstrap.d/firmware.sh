# shellcheck shell=bash
# Sourced by tools/_bootstrap.sh (with $ROOT set and .venv/bin on PATH): makes PlatformIO build
# the firmware offline. PlatformIO (pip, see pyproject.toml's dev extras) would otherwise fetch
# its platform, toolchain and tool-scons from its registry. The platform and toolchain are local
# folders referenced by symlink:// in firmware/platformio.ini; tool-scons is registered here.
# Idempotent and silent when already set up.

# Per checkout, inside the ignored build area, so CI's fresh clone starts from nothing.
export PLATFORMIO_CORE_DIR="${PLATFORMIO_CORE_DIR:-$ROOT/build/pio-core}"
export PLATFORMIO_SETTING_ENABLE_TELEMETRY=No
export PLATFORMIO_SETTING_CHECK_PLATFORMIO_INTERVAL=3650
export PLATFORMIO_SETTING_CHECK_PRUNE_SYSTEM_THRESHOLD=0

_mousepose_register_tool_scons() {
    local dir="$ROOT/firmware/platforms/tool-scons"
    local link="$PLATFORMIO_CORE_DIR/packages/tool-scons.pio-link"
    local want
    # owner "platformio" is what PlatformIO's own requirement matches; `pio pkg install -t
    # symlink://...` would record owner null, which PlatformIO then ignores.
    want=$(printf '{"cwd": "%s", "spec": {"owner": "platformio", "id": null, "name": "tool-scons", "requirements": null, "uri": "symlink://%s"}}' "$dir" "$dir")
    [ "$(cat "$link" 2>/dev/null)" = "$want" ] && return 0
    mkdir -p "$(dirname "$link")"
    printf '%s' "$want" > "$link.tmp" && mv "$link.tmp" "$link"
}
_mousepose_register_tool_scons
unset -f _mousepose_register_tool_scons
