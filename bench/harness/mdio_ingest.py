#!/usr/bin/env python3
"""MDIO ingest peer: convert a post-stack 3D SEG-Y file to MDIO v1.

    mdio_ingest.py SEGY_IN MDIO_OUT

Uses the multidimio >= 1.0 Python API, segy_to_mdio(spec, template, in, out).
The SEG-Y Rev 1 standard spec already indexes inline at byte 189 and
crossline at byte 193 (both int32); we assert that rather than trust it.
(The `mdio segy import` CLI in multidimio 1.1.3 still calls the pre-1.0
keyword API and fails, hence the API call here.)

MDIO refuses a Rev 0/1 file whose coordinate scalar (trace byte 71) is 0
("Invalid coordinate scalar"); SEG-Y Rev 1 indeed requires a non-zero one.
When the first trace has 0 we override it to 1 on read with the segy
library's documented SegyHeaderOverrides and say so on stdout, so the
ingest still runs in full and the report can footnote it.
"""
import json
import struct
import sys

from mdio import segy_to_mdio
from mdio.builder.template_registry import get_template
from segy.config import SegyHeaderOverrides
from segy.standards import get_segy_standard


def first_coordinate_scalar(path):
    """Big-endian int16 at trace byte 71 of the first trace (after 3600 header bytes)."""
    with open(path, "rb") as f:
        f.seek(3504)  # binary header bytes 3505-3506: number of extended text headers
        (n_ext,) = struct.unpack(">h", f.read(2))
        f.seek(3600 + 3200 * max(n_ext, 0) + 70)
        return struct.unpack(">h", f.read(2))[0]


def main():
    src, dst = sys.argv[1], sys.argv[2]
    spec = get_segy_standard(1.0)
    byte = {f.name: f.byte for f in spec.trace.header.fields}
    assert byte["inline"] == 189 and byte["crossline"] == 193, byte
    overrides, notes = None, []
    if first_coordinate_scalar(src) == 0:
        overrides = SegyHeaderOverrides(trace_header={"coordinate_scalar": 1})
        notes.append("coordinate scalar 0 in file, overridden to 1 on read")
    segy_to_mdio(segy_spec=spec, mdio_template=get_template("PostStack3DTime"),
                 input_path=src, output_path=dst, overwrite=True,
                 segy_header_overrides=overrides)
    print(json.dumps({"notes": notes}))


if __name__ == "__main__":
    main()
