"""run.h5 opened by other tools: its HDF5 dimension scales give xarray (h5netcdf engine) named
dimensions and coordinates (issue #14, section 2; docs/cosim.md)."""
from __future__ import annotations

import h5py
import numpy as np
import pytest
from test_record import PLANT_NAMES, PRESENTATIONS, UNIT_NAMES, WEIGHT_NAMES, new_writer, random_rows, write_rows

from cosim.core.record import RunWriter, load_run

xr = pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")


def write_run(path, **kwargs):
    rows = random_rows(40, seed=5)
    with new_writer(path, sample_every=2, weights_every=5, chunk_rows=8, **kwargs) as writer:
        write_rows(writer, rows, range(40))
        for presentation in PRESENTATIONS:
            writer.add_presentation(**presentation)
    return rows


def test_xarray_opens_a_run_with_named_dimensions_and_coordinates(tmp_path):
    write_run(tmp_path / "run.h5")
    run = load_run(tmp_path / "run.h5")
    with xr.open_dataset(tmp_path / "run.h5", engine="h5netcdf") as ds:
        assert ds["activities"].dims == ("t", "unit")
        assert ds["weights"].dims == ("weights_t", "weight")
        assert ds["plant"].dims == ("t", "signal")
        assert ds["target_xy"].dims == ("t", "xy")
        assert ds["sp"].dims == ("t", "sp_unit")
        assert ds["presentations"].dims == ("presentation",)
        assert ds.sizes == {"t": 20, "weights_t": 8, "unit": len(UNIT_NAMES),
                            "weight": len(WEIGHT_NAMES), "signal": len(PLANT_NAMES), "xy": 2,
                            "sp_unit": 6, "presentation": len(PRESENTATIONS)}
        assert list(ds["unit"].values) == UNIT_NAMES
        assert list(ds["weight"].values) == WEIGHT_NAMES
        assert list(ds["signal"].values) == PLANT_NAMES
        assert list(ds["xy"].values) == ["x", "y"]
        assert list(ds["presentation"].values) == [p["index"] for p in PRESENTATIONS]
        np.testing.assert_array_equal(ds["t"].values, run.t)
        np.testing.assert_array_equal(ds["weights_t"].values, run.weights_t)
        # selection by name and time, as the load_run accessors give it
        np.testing.assert_array_equal(ds["activities"].sel(unit="M3").values, run.unit("M3"))
        np.testing.assert_array_equal(ds["plant"].sel(signal="hand_y").values, run.signal("hand_y"))
        np.testing.assert_array_equal(ds["weights"].sel(weight="M2->CE1").values,
                                      run.weight("M2->CE1"))
        np.testing.assert_array_equal(ds["plant"].sel(t=run.t[3], signal="hand_x").values,
                                      run.signal("hand_x")[3])
        assert ds["t"].attrs["units"] == "s" and ds.attrs["format"] == "cosim-run"


def test_a_resumed_file_keeps_its_dimension_scales(tmp_path):
    rows = random_rows(40, seed=5)
    writer = new_writer(tmp_path / "cut.h5", sample_every=2, weights_every=5, chunk_rows=8)
    write_rows(writer, rows, range(17))
    writer.add_presentation(**PRESENTATIONS[0])
    writer.flush()
    counts = writer.counts()
    write_rows(writer, rows, range(17, 25))          # after the "checkpoint", then a "kill"
    writer.add_presentation(**PRESENTATIONS[1])
    writer.flush()
    writer._file.close()
    with RunWriter.reopen(tmp_path / "cut.h5", **counts, chunk_rows=8) as resumed:
        write_rows(resumed, rows, range(17, 40))
        for presentation in PRESENTATIONS[1:]:
            resumed.add_presentation(**presentation)
    write_run(tmp_path / "whole.h5")
    with h5py.File(tmp_path / "whole.h5", "r") as whole, h5py.File(tmp_path / "cut.h5", "r") as cut:
        assert set(cut) == set(whole)
        for name in whole:
            np.testing.assert_array_equal(cut[name][()], whole[name][()], err_msg=name)
        for name in ("activities", "weights", "plant", "target_xy", "sp", "presentations"):
            assert [d[0].name for d in cut[name].dims] == [d[0].name for d in whole[name].dims]
    with xr.open_dataset(tmp_path / "cut.h5", engine="h5netcdf") as ds:
        assert ds.sizes["t"] == 20 and ds.sizes["presentation"] == len(PRESENTATIONS)


def test_a_run_without_plastic_weights_opens_too(tmp_path):
    with RunWriter(tmp_path / "run.h5", meta={}, unit_names=["S_P0"], weight_names=[],
                   plant_signal_names=["hand_x", "hand_y"], chunk_rows=4) as writer:
        for k in range(10):
            writer.append_block(0.01 * k, [k], [], [0.1 * k, 0.2], [0.3, 0.3], np.zeros(6))
    with xr.open_dataset(tmp_path / "run.h5", engine="h5netcdf") as ds:
        assert ds["weights"].shape == (10, 0) and ds.sizes["weight"] == 0
        np.testing.assert_array_equal(ds["activities"].sel(unit="S_P0").values, np.arange(10))
