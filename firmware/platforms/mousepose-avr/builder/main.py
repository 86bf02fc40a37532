"""SCons builder of the local mousepose AVR platform.

Bare avr-libc (no Arduino core): compiles the project's sources with the avr-* tools found in
the toolchain package (symlinks to Debian's gcc-avr), links the .elf, makes the .hex, prints
flash/RAM use, and uploads with Debian's avrdude through the MEGA's stk500v2 bootloader.
"""

from os.path import join

from SCons.Script import (  # pylint: disable=import-error
    AlwaysBuild,
    Builder,
    Default,
    DefaultEnvironment,
)

env = DefaultEnvironment()
board = env.BoardConfig()
mcu = board.get("build.mcu")

toolchain_dir = env.PioPlatform().get_package_dir("toolchain-atmelavr")
if toolchain_dir:
    env.PrependENVPath("PATH", join(toolchain_dir, "bin"))

env.Replace(
    AR="avr-gcc-ar",
    AS="avr-gcc",
    CC="avr-gcc",
    CXX="avr-g++",
    GDB="avr-gdb",
    OBJCOPY="avr-objcopy",
    RANLIB="avr-gcc-ranlib",
    SIZETOOL="avr-size",
    ARFLAGS=["rc"],
    PROGSUFFIX=".elf",
    SIZEPROGREGEXP=r"^(?:\.text|\.data|\.bootloader)\s+(\d+).*",
    SIZEDATAREGEXP=r"^(?:\.data|\.bss|\.noinit)\s+(\d+).*",
    SIZECHECKCMD="$SIZETOOL -A -d $SOURCES",
    SIZEPRINTCMD="$SIZETOOL -C --mcu=%s $SOURCES" % mcu,
)

env.Append(
    ASFLAGS=["-x", "assembler-with-cpp", "-mmcu=%s" % mcu],
    CCFLAGS=[
        "-Os",
        "-Wall",
        "-Wextra",
        "-ffunction-sections",
        "-fdata-sections",
        "-flto",
        "-mmcu=%s" % mcu,
    ],
    CFLAGS=["-std=gnu11"],
    CPPDEFINES=[("F_CPU", "$BOARD_F_CPU")],
    LINKFLAGS=["-Os", "-mmcu=%s" % mcu, "-Wl,--gc-sections", "-flto", "-fuse-linker-plugin"],
    LIBS=["m"],
    BUILDERS=dict(
        ElfToHex=Builder(
            action=env.VerboseAction(
                " ".join(["$OBJCOPY", "-O", "ihex", "-R", ".eeprom", "$SOURCES", "$TARGET"]),
                "Building $TARGET",
            ),
            suffix=".hex",
        )
    ),
)

target_elf = env.BuildProgram()
target_hex = env.ElfToHex(join("$BUILD_DIR", "${PROGNAME}"), target_elf)
env.Depends(target_hex, "checkprogsize")

target_size = env.AddPlatformTarget(
    "size",
    target_elf,
    env.VerboseAction("$SIZEPRINTCMD", "Calculating size $SOURCE"),
    "Program Size",
    "Calculate program size",
)

# avrdude from Debian; "wiring" is stk500v2 with the DTR reset the MEGA's bootloader expects.
env.Replace(
    UPLOADER="avrdude",
    UPLOADERFLAGS=[
        "-p", mcu,
        "-c", board.get("upload.protocol", "wiring"),
        "-b", str(board.get("upload.speed", 115200)),
        "-P", '"$UPLOAD_PORT"',
        "-D",
    ],
    UPLOADCMD="$UPLOADER $UPLOADERFLAGS -U flash:w:$SOURCES:i",
)
env.AddPlatformTarget(
    "upload",
    target_hex,
    [
        env.VerboseAction(env.AutodetectUploadPort, "Looking for upload port..."),
        env.VerboseAction("$UPLOADCMD", "Uploading $SOURCE"),
    ],
    "Upload",
)

AlwaysBuild(target_size)
Default([target_hex, target_size])
