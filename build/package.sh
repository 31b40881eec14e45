#!/usr/bin/env bash
# Builds the FMI 2.0 Co-Simulation FMU target/fmu/AgglomerateCompression.fmu:
#   modelDescription.xml                      (committed, checked against the variable table)
#   binaries/linux64/AgglomerateCompression.so
#   resources/  built-in structures as CSV + README.txt
#   documentation/index.html
# Needs: the Rust toolchain, python3 and zip (build/setup.sh installs them; the harness, not
# built here, needs libclang for the bindgen of fmi-sys). Honours CARGO_TARGET_DIR. Prints the
# path of the .fmu at the end.
#
# Only the crate agglomerate_fmu is built (-p): the FMU links what the model and its FMI
# export need, and none of the tools' dependencies (the workspace's crate tools/).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
TARGET="${CARGO_TARGET_DIR:-$ROOT/target}"
MODEL=AgglomerateCompression

for tool in cargo python3 zip; do
    command -v "$tool" >/dev/null || { echo "package.sh: $tool not found" >&2; exit 1; }
done
if [ "$(uname -s)" != Linux ]; then
    echo "package.sh: only the linux64 binary is packaged; run this on Linux" >&2
    exit 1
fi
if [ "$(uname -m)" != x86_64 ]; then
    echo "package.sh: warning: building on $(uname -m); FMI 2.0 'linux64' means x86_64" >&2
fi

STAGE="$TARGET/fmu/stage"
FMU="$TARGET/fmu/$MODEL.fmu"
rm -rf "$STAGE"
mkdir -p "$STAGE/binaries/linux64" "$STAGE/resources" "$STAGE/documentation"

echo "== building the shared library (release)"
cargo build --release -p agglomerate_fmu --lib --bin write_model_description --bin write_resources
cp "$TARGET/release/libagglomerate_fmu.so" "$STAGE/binaries/linux64/$MODEL.so"

echo "== checking modelDescription/modelDescription.xml against the variable table"
"$TARGET/release/write_model_description" --check "$ROOT/modelDescription/modelDescription.xml"

cp "$ROOT/modelDescription/modelDescription.xml" "$STAGE/modelDescription.xml"
# The release profile keeps debug info for profiling; the FMU ships without it.
if command -v strip >/dev/null 2>&1; then
    strip --strip-debug "$STAGE/binaries/linux64/$MODEL.so"
fi
"$TARGET/release/write_resources" "$STAGE/resources"
"$TARGET/release/write_model_description" --documentation "$STAGE/documentation/index.html"

echo "== checking the exported fmi2 functions"
python3 - "$STAGE/binaries/linux64/$MODEL.so" <<'PY'
import ctypes, sys
names = """GetTypesPlatform GetVersion SetDebugLogging Instantiate FreeInstance SetupExperiment
EnterInitializationMode ExitInitializationMode Terminate Reset GetReal GetInteger GetBoolean
GetString SetReal SetInteger SetBoolean SetString GetFMUstate SetFMUstate FreeFMUstate
SerializedFMUstateSize SerializeFMUstate DeSerializeFMUstate GetDirectionalDerivative
SetRealInputDerivatives GetRealOutputDerivatives DoStep CancelStep GetStatus GetRealStatus
GetIntegerStatus GetBooleanStatus GetStringStatus""".split()
assert len(names) == 34
lib = ctypes.CDLL(sys.argv[1])
missing = [n for n in names if not hasattr(lib, "fmi2" + n)]
if missing:
    sys.exit("missing exports: " + ", ".join("fmi2" + n for n in missing))
lib.fmi2GetVersion.restype = ctypes.c_char_p
lib.fmi2GetTypesPlatform.restype = ctypes.c_char_p
assert lib.fmi2GetVersion() == b"2.0" and lib.fmi2GetTypesPlatform() == b"default"

# Nothing else: the defined global symbols of the ELF dynamic symbol table (.dynsym), read
# with the standard library only (no binutils on a fresh machine).
import struct
data = open(sys.argv[1], "rb").read()
assert data[:4] == b"\x7fELF" and data[4] == 2 and data[5] == 1, "not a 64-bit little-endian ELF"
shoff, = struct.unpack_from("<Q", data, 0x28)
shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + k * shentsize) for k in range(shnum)]
SHT_DYNSYM = 11
exported = set()
for _name, kind, _flags, _addr, off, size, link, _info, _align, entsize in sections:
    if kind != SHT_DYNSYM:
        continue
    strtab = sections[link]
    for k in range(size // entsize):
        st_name, st_info, st_other, st_shndx = struct.unpack_from("<IBBH", data, off + k * entsize)
        binding, visibility = st_info >> 4, st_other & 3
        # Defined (section index not UND), GLOBAL or WEAK, default visibility.
        if st_shndx != 0 and binding in (1, 2) and visibility == 0:
            start = strtab[4] + st_name
            exported.add(data[start:data.index(b"\0", start)].decode())
extra = sorted(exported - {"fmi2" + n for n in names})
if extra:
    sys.exit(f"{len(extra)} exports besides the 34 fmi2 functions: " + ", ".join(extra[:20]))
print(f"exactly the 34 fmi2 functions exported ({len(exported)} defined dynamic symbols)")
PY

echo "== zipping"
rm -f "$FMU"
(cd "$STAGE" && zip -r -X -q "$FMU" modelDescription.xml binaries resources documentation)
echo "$FMU"
