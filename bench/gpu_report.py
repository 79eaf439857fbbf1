#!/usr/bin/env python3
"""bench section `gpu`: the RESULTS.md block from `cargo bench --bench gpu` output.

    gpu_report.py --json GPU.json --seisocc BIN --out BLOCK.md
"""
import argparse
import json
import os

from report import load_line, machine_lines, md_table, versions


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", required=True)
    ap.add_argument("--seisocc", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    start = os.getloadavg()
    data = json.load(open(a.json))
    out = ["## gpu: the GPU box occlusion vs our CPU path, same machine\n"]
    out += machine_lines() + versions(a.seisocc, ["numpy"]) + [load_line(start), ""]
    if "error" in data:
        out.append(f"**No GPU adapter: {data['error']}** (install mesa-vulkan-drivers for lavapipe)\n")
        open(a.out, "w").write("\n".join(out) + "\n")
        return 1
    ad = data["adapter"]
    software = ad["device_type"] == "Cpu"
    out.append(f"- adapter: {ad['name']} ({ad['backend']}, {ad['device_type']}; {ad['driver']}), "
               f"max storage binding {ad['max_storage_buffer_binding_size'] >> 20} MiB; CPU path on "
               f"{data['threads']} threads")
    if software:
        out.append("- **A software adapter (lavapipe): correctness only — its times are a CPU "
                   "renderer's, not a GPU's, and mean nothing.**")
    out.append("")
    out.append("Box mask, zero boundary, linear mapping. GPU s = quantise on the CPU, upload, three "
               "running-sum dispatches, download, divide on the CPU (best of the runs); upload / "
               "compute / download = host wall time of each stage per run. identical = the GPU's "
               "result is the CPU's bit for bit.\n")
    rows = []
    for r in data["rows"]:
        rows.append([r["case"], r["r"], r["cpu_s"], r["gpu_s"], f"{r['gpu_s'] / r['cpu_s']:.2f}×",
                     r["upload_s"], r["compute_s"], r["download_s"], f"{r['dispatches']:.0f}",
                     "yes" if r["identical"] else f"**NO** ({r['max_abs_diff']:.1e})"])
    out.append(md_table(["case", "r", "CPU s", "GPU s", "GPU / CPU", "upload s", "compute s",
                         "download s", "dispatches", "identical"], rows))
    ok = all(r["identical"] for r in data["rows"])
    out.append(f"\nGoals: bit-identical on every row → {'**met**' if ok else '**NOT met**'}; "
               "250³ r = 10 well under 10 ms on a GPU, and within 3× of the card's memory bandwidth: "
               + ("**not measured** (no GPU lent; lavapipe times mean nothing)" if software else
                  f"250³ r = 10 took {next(r['gpu_s'] for r in data['rows'] if r['case'] == 'constant 250^3' and r['r'] == 10):.4f} s"))
    open(a.out, "w").write("\n".join(out) + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
