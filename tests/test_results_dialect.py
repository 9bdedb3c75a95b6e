"""The one CSV dialect of results, references and the bridge log (``ip3d.cosim.results``): FMPy
and pandas read it as it is, with the variable names; the units are in ``NAME.units.json``;
older ``name [unit]`` files are still read; a streamed file is readable while it is written."""
from __future__ import annotations

import json
import math

import numpy as np
import pandas
import pytest
from fmpy.util import read_csv as fmpy_read_csv

from ip3d.cosim import references
from ip3d.cosim.blocks import PulseDisturbance
from ip3d.cosim.master import System, simulate
from ip3d.cosim.results import CsvStream, ResultsError, read_results, units_path, write_csv
from ip3d.hardware_io.log import LOG_COLUMNS
from ip3d.hardware_io.log import CycleLog, LogError, read_log, require

NAMES = ["time", "observer.X_hat[1]", "rig.psi", "camera.vision_ok"]
UNITS = {"time": "s", "observer.X_hat[1]": "rad", "rig.psi": "rad"}


def sample(tmp_path):
    columns = {"time": np.array([0.0, 1e-3, 2e-3]), "observer.X_hat[1]": np.array([0.123456789, math.nan, -2e-300]),
               "rig.psi": np.array([math.inf, -math.inf, 3.0]), "camera.vision_ok": np.array([1.0, 0.0, 1.0])}
    return write_csv(tmp_path / "run.csv", columns, UNITS), columns


def test_the_header_is_the_variable_names_and_the_units_are_beside_it(tmp_path):
    path, columns = sample(tmp_path)
    assert path.read_text().splitlines()[0] == ",".join(NAMES)
    assert units_path(path) == tmp_path / "run.units.json"
    assert json.loads(units_path(path).read_text()) == {**UNITS, "camera.vision_ok": ""}
    assert list(json.loads(units_path(path).read_text())) == NAMES  # in column order
    table = read_results(path)
    assert list(table.columns) == NAMES and table.units == {**UNITS, "camera.vision_ok": ""}
    assert table.units_from == str(units_path(path))
    for name in NAMES:
        np.testing.assert_array_equal(table.columns[name], columns[name])  # 9 digits: these exactly
    assert list(table.lines) == [2, 3, 4]


def test_fmpy_reads_it_as_it_is(tmp_path):
    path, columns = sample(tmp_path)
    trajectories = fmpy_read_csv(path)
    assert trajectories.dtype.names == tuple(NAMES)
    for name in NAMES:
        np.testing.assert_array_equal(trajectories[name], columns[name])
    assert fmpy_read_csv(path, variable_names=["rig.psi"]).dtype.names == ("time", "rig.psi")


def test_pandas_reads_it_as_it_is(tmp_path):
    path, columns = sample(tmp_path)
    frame = pandas.read_csv(path)
    assert list(frame.columns) == NAMES
    for name in NAMES:
        np.testing.assert_array_equal(frame[name].to_numpy(), columns[name])
    # a column of whole numbers ("1", "0") comes as integers unless asked for floats
    assert frame["camera.vision_ok"].dtype == np.int64
    assert all(dtype == np.float64 for dtype in pandas.read_csv(path, dtype=float).dtypes)


def test_names_the_dialect_cannot_carry_are_refused_when_writing(tmp_path):
    for names, message in [(["t", "x"], "the first column must be 'time'"),
                           (["time", "a,b"], "column name 'a,b' cannot be written"),
                           (["time", 'a"b'], "cannot be written"),
                           (["time", " x"], "cannot be written"),
                           (["time", "x", "x"], "column 'x' given twice")]:
        with pytest.raises(ValueError, match=message):
            CsvStream(tmp_path / "bad.csv").open(names, {})
        assert not (tmp_path / "bad.csv").exists()


def test_a_streamed_file_is_readable_while_it_is_written_and_discard_removes_both(tmp_path):
    stream = CsvStream(tmp_path / "run.csv")
    (tmp_path / "run.units.json").write_text('{"time": "s", "old": "m"}')  # an older run's
    stream.open(["time", "x"], {"time": "s", "x": "m"})
    assert json.loads((tmp_path / "run.units.json").read_text()) == {"time": "s", "x": "m"}
    stream.write(np.array([[0.0, 1.0], [0.5, math.nan]]))
    # not closed: what was written is on disk, whole
    assert read_results(stream.path).columns["x"].tolist()[0] == 1.0
    assert pandas.read_csv(stream.path)["time"].tolist() == [0.0, 0.5]
    assert fmpy_read_csv(stream.path)["time"].tolist() == [0.0, 0.5]
    stream.discard()
    assert not stream.path.exists() and not (tmp_path / "run.units.json").exists()


def test_the_master_streams_a_file_that_pandas_and_fmpy_read(tmp_path):
    stream = CsvStream(tmp_path / "pulse.csv")
    system = System({"pulse": PulseDisturbance("pulse", 1.0, 0.1, 0.2)})
    result = simulate(system, 0.5, 1e-3, sink=stream)
    stream.close()
    frame = pandas.read_csv(stream.path)
    assert list(frame.columns) == ["time", *result.columns]
    np.testing.assert_allclose(frame["pulse.y"], result["pulse.y"], rtol=1e-8)
    assert fmpy_read_csv(stream.path).dtype.names == ("time", *result.columns)
    assert read_results(stream.path).units == {"time": "s", **{n: result.units.get(n, "") for n in result.columns}}


def test_a_torn_last_line_is_dropped_or_refused(tmp_path):
    path, _ = sample(tmp_path)
    with path.open("a") as handle:
        handle.write("0.003,1,2")  # a crash cut the row short
    assert len(read_results(path).columns["time"]) == 3
    with pytest.raises(ResultsError, match=r"run\.csv: line 5 has no line end: the file was cut short"):
        read_results(path, complete=True)


def test_a_csv_without_its_units_file_is_refused(tmp_path):
    path, _ = sample(tmp_path)
    units_path(path).unlink()
    with pytest.raises(ResultsError, match=rf"{path}: no units file {units_path(path)} beside it"):
        read_results(path)


OLD_LOG = ("time [s],cycle,x_m [m],Vx_applied [V]\r\n"
           "0,0,0.001,0\r\n"
           "0.001,1,,3\r\n")


def test_an_older_log_with_units_in_its_header_is_still_read(tmp_path):
    path = tmp_path / "old.csv"
    path.write_text(OLD_LOG, newline="")
    log = read_log(path)
    assert list(k for k in log if k != "units") == ["time", "cycle", "x_m", "Vx_applied"]
    assert log["units"] == {"time": "s", "cycle": "", "x_m": "m", "Vx_applied": "V"}
    assert math.isnan(log["x_m"][1]) and log["Vx_applied"][1] == 3.0  # an empty cell of the old logs
    require(log, ["time", "x_m", "Vx_applied"], "identify")
    path.write_text(OLD_LOG.replace("x_m [m]", "x_m [mm]"), newline="")
    with pytest.raises(LogError, match=rf"^{path}: line 1: column 'x_m' has \[mm\], expected \[m\]$"):
        require(read_log(path), ["x_m"], "identify")


def test_an_older_reference_reads_as_the_new_one():
    """The references were converted, values untouched: the old file's lines are the new ones."""
    reference = references.read_reference("lqr")
    assert list(reference.columns) == list(references.SIGNALS)
    assert reference.units == {"rig.psi": "rad", "rig.theta": "rad", "rig.x": "m", "rig.y": "m",
                               "controller.Vx": "V", "controller.Vy": "V"}
    path = references.REFERENCE_DIR / "lqr.csv"
    assert list(pandas.read_csv(path).columns) == ["time", *references.SIGNALS]


def test_legacy_cells_are_not_taken_from_a_file_with_a_units_file(tmp_path):
    """A name may hold brackets (``observer.X_hat[1]``): with a units file the header is
    taken as it is, and a units file that does not match it is refused."""
    path = tmp_path / "run.csv"
    path.write_text("time,x [m]\n0,1\n")
    units_path(path).write_text('{"time": "s", "x": "m"}')
    with pytest.raises(ResultsError, match=r"no unit for the column 'x \[m\]'"):
        read_results(path)


def test_the_bridge_log_is_the_same_dialect(tmp_path):
    log = CycleLog(tmp_path / "run.csv", LOG_COLUMNS)
    row = [0.001 * k for k in range(len(LOG_COLUMNS))]
    row[1], row[-1], row[9] = 123456789012, 65535, None  # integers written exactly; None is nan
    log.write(row)
    with pytest.raises(ValueError, match="column 'time': 'x' is not a number"):
        log.write(["x"] + row[1:])
    log.close()
    text = (tmp_path / "run.csv").read_text().splitlines()
    assert text[0] == ",".join(LOG_COLUMNS) and text[1].split(",")[1] == "123456789012" and len(text) == 2
    assert text[1].split(",")[9] == "nan"
    assert fmpy_read_csv(tmp_path / "run.csv").dtype.names == tuple(LOG_COLUMNS)
    assert list(pandas.read_csv(tmp_path / "run.csv").columns) == list(LOG_COLUMNS)
    data = read_log(tmp_path / "run.csv")
    assert data["units"] == LOG_COLUMNS and data["cycle"][0] == 123456789012
    require(data, list(LOG_COLUMNS), "identify")


def test_the_scenarios_have_one_location():
    from ip3d.cosim import scenario
    from ip3d import paths

    assert scenario.SCENARIO_DIR is paths.SCENARIO_DIR and references.SCENARIO_DIR is paths.SCENARIO_DIR
    assert sorted(p.stem for p in paths.SCENARIO_DIR.glob("*.toml")) == ["lqr", "mrac"]


def test_a_units_file_that_cannot_be_written_leaves_no_csv(tmp_path):
    (tmp_path / "run.units.json").mkdir()  # in the way of the units file
    with pytest.raises(OSError, match=r"run\.units\.json: is a directory"):
        CsvStream(tmp_path / "run.csv").open(["time"], {"time": "s"})
    assert not (tmp_path / "run.csv").exists()
    with pytest.raises(OSError, match="is not a regular file"):
        CsvStream(tmp_path / "run.units.json").open(["time"], {"time": "s"})


def test_a_bridge_log_replaces_an_earlier_one_only_when_it_has_a_row(tmp_path):
    """A run refused before its first cycle must not leave a header-only log over a good one."""
    from ip3d.hardware_io.log import partial_path

    earlier = CycleLog(tmp_path / "run.csv", LOG_COLUMNS)
    earlier.write([0.5] * len(LOG_COLUMNS))
    assert earlier.close() and earlier.kept
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert set(before) == {"run.csv", "run.units.json"}
    refused = CycleLog(tmp_path / "run.csv", LOG_COLUMNS)
    assert partial_path(tmp_path / "run.csv").is_file()  # the rows go aside while the run goes on
    assert (tmp_path / "run.csv").read_bytes() == before["run.csv"]
    assert not refused.close() and not refused.kept
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # untouched, nothing left beside it
    replacing = CycleLog(tmp_path / "run.csv", LOG_COLUMNS)
    replacing.write([0.25] * len(LOG_COLUMNS))
    replacing.write([0.75] * len(LOG_COLUMNS))
    assert replacing.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.units.json"]
    assert list(read_log(tmp_path / "run.csv")["time"]) == [0.25, 0.75]


def test_a_bridge_log_whose_units_file_is_in_the_way_is_refused_before_the_run(tmp_path):
    (tmp_path / "run.units.json").mkdir()
    with pytest.raises(OSError, match=r"run\.units\.json is not a regular file"):
        CycleLog(tmp_path / "run.csv", LOG_COLUMNS)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.units.json"]
