"""bench/run bilateral: heads the block `cargo bench --bench bilateral` wrote with the machine,
the versions and the load, for bench/RESULTS.md."""
import argparse
import os

from report import load_line, machine_lines, versions


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--block", required=True, help="the Markdown the bench wrote")
    ap.add_argument("--render", help="bilateral_render.py's table, appended")
    ap.add_argument("--seisocc", required=True)
    ap.add_argument("--load", required=True, help="1/5/15-minute load at the start, comma-separated")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    start = tuple(float(x) for x in a.load.split(","))
    out = ["## bilateral: edge-preserving occlusion, its speed against its error, and the thesis's scenes\n"]
    out += machine_lines() + versions(a.seisocc, ["numpy"]) + [load_line(start), ""]
    out.append(open(a.block).read())
    if a.render and os.path.exists(a.render):
        out.append(open(a.render).read())
    open(a.out, "w").write("\n".join(out) + "\n")
    return 0 if os.path.getsize(a.block) > 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
