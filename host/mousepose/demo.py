"""`./tools/demo`: the main job, end to end, with no hardware.

Stage 1 (this version): decode the protocol's conformance vectors as one noisy stream and
show what the decoder makes of every frame and every piece of garbage. Later stages run the
real firmware in the virtual rig and the pose estimator (see the README).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .protocol import decode_bytes

ROOT = Path(__file__).resolve().parents[2]


def main() -> int:
    vectors = json.loads((ROOT / "protocol" / "vectors" / "vectors.json").read_text())["vectors"]
    stream = b"".join(bytes.fromhex(v["wire"]) for v in vectors)
    events, counters = decode_bytes(stream)
    print(f"decoding {len(vectors)} conformance vectors as one {len(stream)}-byte stream")
    for e in events:
        if e.ok:
            f = e.fields
            extra = f" seq={f['seq']} n={f['n']}" if "seq" in f and "n" in f else ""
            print(f"  @{e.offset:5d}  OK   {e.type.name:<15}{extra}")
        else:
            print(f"  @{e.offset:5d}  {e.status.value:<13} {e.length} bytes dropped, decoder resynced")
    c = counters
    print(f"frames ok {c.frames_ok}, errors {sum(c.errors.values())}, bytes discarded "
          f"{c.bytes_discarded}/{c.bytes_in}, seq gaps {c.seq_gaps}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
