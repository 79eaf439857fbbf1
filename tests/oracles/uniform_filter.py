#!/usr/bin/env python3
"""Oracle for the occlusion tests: scipy.ndimage.uniform_filter of a mapped volume.

Usage:
  uniform_filter.py IN.f64 I J K SX SY SZ OUT.f64
      IN holds raw little-endian float64 values in C order, shape (I, J, K): the visibility
      M(S(a)) the test computed (0 at invalid voxels). The box sizes SX, SY, SZ are 2r+1 per
      axis. mode='constant', cval=0.0: outside the volume counts as 0 and every voxel divides
      by the full box (seisocc's `zero` boundary). Writes raw little-endian float64 in the same
      order to OUT.f64 and prints {"shape": [...], "sizes": [...]}.
"""
import json
import sys

import numpy as np
from scipy import ndimage


def main(argv):
    if len(argv) != 9:
        sys.exit(__doc__)
    shape = tuple(int(x) for x in argv[2:5])
    sizes = tuple(int(x) for x in argv[5:8])
    v = np.fromfile(argv[1], dtype="<f8")
    if v.size != int(np.prod(shape)):
        sys.exit(f"{argv[1]}: {v.size} values, shape {shape} needs {int(np.prod(shape))}")
    v = v.reshape(shape)
    out = ndimage.uniform_filter(v, size=sizes, output=np.float64, mode="constant", cval=0.0)
    np.ascontiguousarray(out, dtype="<f8").tofile(argv[8])
    print(json.dumps({"shape": list(out.shape), "sizes": list(sizes)}))


if __name__ == "__main__":
    main(sys.argv)
