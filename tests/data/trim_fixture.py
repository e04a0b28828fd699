"""Make ``original_open_loop.npz`` (the brain's fidelity test data) from the shared fixture.

Run once from the repository root where ``../shared`` exists:

    python tests/data/trim_fixture.py [path/to/original_brain_open_loop.npz]

It keeps what tests/test_brain_fidelity.py compares, in this project's unit names: the afferent
table; for B1 (5 s) and B2 (the first 10 s) the S_P pattern, the activities on a 10 ms grid
(float32: far below the 1e-3 tolerance), every synapse's initial weight (plant->A excluded),
and for B2 the weights of the plastic synapses at 0 and 10 s.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent))

from brain.open_loop import original_unit_name  # noqa: E402

DEFAULT = HERE.parent.parent.parent / "shared" / "reference" / "fixtures" / \
    "original_brain_open_loop.npz"


def main(src: Path = DEFAULT) -> Path:
    d = np.load(src)
    names = np.array([original_unit_name(p, int(i))
                      for p, i in zip(d["unit_pop"], d["unit_pop_idx"])])
    out = {"unit_names": names, "aff_table": d["aff_table"]}
    for tag, t_end in (("B1", 5.0), ("B2", 10.0)):
        t = d[f"{tag}_t"]
        rows = np.flatnonzero((np.round(t / 0.005).astype(int) % 2 == 0) & (t <= t_end + 1e-9))
        out[f"{tag}_t"] = t[rows]
        out[f"{tag}_act"] = d[f"{tag}_act_f64"][rows].astype(np.float32)
        out[f"{tag}_SP"] = d[f"{tag}_SP"]
        pre, post = d[f"{tag}_syn_pre"], d[f"{tag}_syn_post"]
        keep = pre >= 0
        out[f"{tag}_pre"] = names[pre[keep]]
        out[f"{tag}_post"] = names[post[keep]]
        out[f"{tag}_type"] = d[f"{tag}_syn_type"][keep]
        out[f"{tag}_w0"] = d[f"{tag}_w0"][keep]
    out["B1_SP_II_ss"] = d["B1_SP_II_ss"]
    pi = d["B2_plastic_idx"]
    rows = [int(np.flatnonzero(np.isclose(d["B2_tW"], t))[0]) for t in (0.0, 10.0)]
    out["B2_plastic_pre"] = names[d["B2_syn_pre"][pi]]
    out["B2_plastic_post"] = names[d["B2_syn_post"][pi]]
    out["B2_plastic_type"] = d["B2_syn_type"][pi]
    out["B2_W_0_10"] = d["B2_W_f64"][rows]
    dst = HERE / "original_open_loop.npz"
    np.savez_compressed(dst, **out)
    return dst


if __name__ == "__main__":
    path = main(Path(sys.argv[1])) if len(sys.argv) > 1 else main()
    print(path, f"{path.stat().st_size / 1e6:.2f} MB")
