"""``ip3d identify LOG``: the cart model of paper section 3 from a log of voltage steps.

Each axis is ``v' = -a v + b V``. With the voltage held over each logged cycle (as the
drives apply it), the position over one cycle of length dt is exactly

    v(k+1) = e v(k) + (b/a)(1 - e) V(k),  e = exp(-a dt)
    x(k+1) = x(k) + v(k)(1 - e)/a + (b/a) V(k) (dt - (1 - e)/a)

and (a, b, v0) are fitted by least squares to the logged encoder positions (which is
robust to the encoders' quantization, unlike differentiating them).
"""
from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np

__all__ = ["AxisFit", "IdentifyError", "fit_axis", "identify_log", "run_identify", "MIN_SAMPLES", "MAX_RESTARTS"]

MIN_SAMPLES = 50  # finite samples an axis needs
# intervals of unknown voltage an axis may restart after: each adds two parameters, and the
# fit's cost grows with their number times the samples (a log whose voltage changes every
# cycle, with 2 % of the packets lost, took 25 s for 5 s of log; a step program has a few)
MAX_RESTARTS = 20
AXES = {"x": ("x_m", "Vx_applied"), "y": ("y_m", "Vy_applied")}  # axis: (position, voltage) columns


class IdentifyError(ValueError):
    """The fit failed on usable data (did not converge, a residual that is not finite, an a
    that is not a cart's or is not determined): the message says why."""


@dataclass(frozen=True)
class AxisFit:
    a: float  # [1/s]
    b: float  # [m/(s2.V)]
    rms_m: float
    samples: int
    restarts: int = 0  # intervals of unknown voltage (lost telemetry) the fit restarted after


def _simulate(a, b, v0, starts, t, position, V, restarts):
    """Positions [m] predicted sample by sample from the initial velocity ``v0``; at each
    restart the position and velocity are the next pair of free parameters in ``starts``
    (free, not the measured position: a single encoder reading is off by its quantization)."""
    x = np.empty_like(t)
    x[0] = position[0]
    v = v0
    free = iter(starts)
    for k in range(len(t) - 1):
        if restarts[k + 1]:
            x[k + 1] = position[k + 1] + next(free)
            v = next(free)
            continue
        dt = t[k + 1] - t[k]
        e = np.exp(-a * dt)
        g = (1 - e) / a
        x[k + 1] = x[k] + v * g + (b / a) * V[k] * (dt - g)
        v = e * v + (b / a) * (1 - e) * V[k]
    return x


def fit_axis(t, position, voltage, restarts=None, lines=None, names=("position", "voltage")) -> AxisFit:
    """Fit a and b of one axis to positions [m] under voltages [V] held per sample.

    Parameters
    ----------
    t, position, voltage : array_like, shape (n,)
        Sample times [s] (increasing), positions [m] and the voltage [V] held over
        (t[k], t[k+1]].
    restarts : array_like of bool, shape (n,), optional
        True at k when the voltage over (t[k-1], t[k]] is unknown (telemetry lost while
        the voltage changed): the prediction restarts there with a position and a
        velocity fitted as extra parameters.
    lines : array_like of int, shape (n,), optional
        The log's line of each sample, for the messages (default: the sample's index).
    names : (str, str)
        The position's and the voltage's column names, for the messages.

    Raises
    ------
    ValueError
        Too few finite samples, or no voltage step.
    IdentifyError
        The fit did not converge, its residual is not finite, a is not positive (not a
        cart) or its time constant is shorter than the samples' spacing (not determined).
    """
    from scipy.optimize import least_squares

    t, position, voltage = (np.asarray(a, dtype=float) for a in (t, position, voltage))
    lines = np.arange(len(t)) if lines is None else np.asarray(lines)
    restarts = np.zeros(len(t), dtype=bool) if restarts is None else np.asarray(restarts, dtype=bool)
    for name, values in zip(("time", *names), (t, position, voltage)):
        if not np.isfinite(values).any():
            raise ValueError(f"no values in column {name!r}")
    good = np.isfinite(t) & np.isfinite(position) & np.isfinite(voltage)
    if not good.all():  # a dropped row hides the voltage over its interval: restart after it
        restarts = restarts | np.concatenate([[False], ~good[:-1]])
    t, position, voltage, restarts, lines = t[good], position[good], voltage[good], restarts[good], lines[good]
    if len(t) < MIN_SAMPLES:
        raise ValueError(f"{len(t)} samples with a finite time, {names[0]} and {names[1]}, need at least "
                         f"{MIN_SAMPLES}")
    if np.ptp(voltage) == 0:
        raise ValueError(f"no voltage step: {names[1]} is {voltage[0]:g} V throughout")
    restarts[0] = False
    n_restarts = int(restarts.sum())
    if n_restarts > MAX_RESTARTS:
        raise ValueError(f"{n_restarts} intervals of unknown voltage (telemetry lost while {names[1]} changed), "
                         f"more than the {MAX_RESTARTS} a fit takes: identify needs a log of a few voltage steps "
                         "(ip3d bridge --voltage-steps), not one whose voltage changes every cycle")

    def residual(p):
        return _simulate(p[0], p[1], p[2], p[3:], t, position, voltage, restarts) - position

    # initial guess: a from a typical DC motor table, b from the steady velocity; the
    # restarts' positions are offsets from the measured one [m]. a is not bounded (the model
    # holds for any a but 0): an a that is not a cart's is refused below, not hidden by a
    # bound the fit would stop short of
    x0 = [10.0, 0.5, 0.0] + [0.0] * (2 * n_restarts)
    with np.errstate(over="ignore", invalid="ignore"):  # a residual that overflows is checked below
        try:
            solution = least_squares(residual, x0=x0, x_scale=[10.0, 0.5, 0.1] + [1e-4, 0.1] * n_restarts)
        except ValueError as error:  # scipy refuses a residual that is not finite at the start
            raise IdentifyError(f"the fit did not start: {error}") from None
        squares = solution.fun ** 2
        rms = float(np.sqrt(np.mean(squares)))
    if not np.isfinite(rms):
        largest = int(np.argmax(np.abs(position)))
        raise IdentifyError(f"the fit did not converge: its residual is not finite (the largest {names[0]} is "
                            f"{position[largest]:g} m, at line {lines[largest]})")
    if not solution.success:
        raise IdentifyError(f"the fit did not converge ({solution.message})")
    a, b = (float(v) for v in solution.x[:2])
    if not a > 0:
        raise IdentifyError(f"the fit gives a = {a:.4g} 1/s (residual {rms * 1e3:.3g} mm RMS): a speed that does "
                            f"not decay by itself is not the rig's cart (v' = -a v + b V with a > 0)")
    sample = float(np.median(np.diff(t)))
    if 1 / a < sample:
        raise IdentifyError(f"the fit gives a = {a:.4g} 1/s, a time constant 1/a shorter than the {sample * 1e3:.3g} ms "
                            "between samples: the log does not determine a")
    return AxisFit(a, b, rms, len(t), n_restarts)


def identify_log(log: dict) -> dict:
    """Fits of both axes from a bridge log (columns time, x_m, y_m, Vx_applied, Vy_applied).

    With the rig's own timestamps (``rig_time``, from the telemetry) the samples are the
    rig's: one per telemetry packet (the bridge may log a packet twice or miss one), and
    the voltage a packet reports is the one applied over the interval that ended with it.
    With the telemetry's sequence numbers (``rig_seq``) the packets the log missed are
    known: where the voltage changed across them, the voltage over that interval is
    unknown and the fit restarts after it (see `fit_axis`).

    Raises :class:`ip3d.hardware_io.log.LogError` for a log that cannot give a fit (columns
    missing, no rows, too few samples, no step, time going back) and :class:`IdentifyError`
    for a fit that failed; both name the file (``log.path`` of a log read by `read_log`).
    """
    from ip3d.hardware_io.log import LogError, require

    path = getattr(log, "path", "the log")
    columns = [*AXES["x"], *AXES["y"]]
    require(log, ["time", *columns, *(name for name in ("rig_time", "rig_seq") if name in log)], "identify")
    lines = np.asarray(getattr(log, "lines", np.arange(len(log["time"])) + 2))
    log = {k: np.asarray(v, dtype=float) for k, v in log.items() if k != "units"}
    log["line"] = lines
    restarts = None
    time_name = "time"
    if "rig_time" in log and np.isfinite(log["rig_time"]).any():
        time_name = "rig_time"
        seq = log.get("rig_seq")
        if seq is not None:
            _check_sequence_numbers(seq, log["line"], path)
        has_seq = seq is not None and np.isfinite(seq).all() and (seq >= 0).all()
        if has_seq:  # one row per packet, in the rig's order (the 16-bit number unwrapped)
            seq = np.unwrap(seq, period=65536)
            keep = np.concatenate([[True], np.diff(seq) > 0])
        else:
            keep = np.concatenate([[True], np.diff(log["rig_time"]) > 0])
        log = {k: v[keep] for k, v in log.items()}
        log["time"] = log["rig_time"]
        if has_seq:
            # packets lost before row k: the voltage over (k-1, k] is known only if the
            # voltages reported at k-1 and k agree (a step program changes it seldom)
            lost = np.concatenate([[False], np.diff(seq[keep]) > 1])
            restarts = {voltage: lost & np.concatenate([[False], np.diff(log[voltage]) != 0])
                        for _, voltage in AXES.values()}
        for _, voltage in AXES.values():  # V[k] is applied over (k, k+1]: shift back
            log[voltage] = np.append(log[voltage][1:], log[voltage][-1])
    _check_time_order(log, time_name, path)
    fits = {}
    for axis, (position, voltage) in AXES.items():
        if not np.isfinite(log[voltage]).any():
            raise LogError(f"{path}: no values in column {voltage!r}")
        if np.nanmax(np.abs(log[voltage])) == 0:
            continue  # this axis was not stepped
        try:
            fits[axis] = fit_axis(log["time"], log[position], log[voltage], None if restarts is None else restarts[voltage],
                                  lines=log["line"], names=(position, voltage))
        except IdentifyError as error:
            raise IdentifyError(f"{path}: axis {axis}: {error}") from None
        except ValueError as error:
            raise LogError(f"{path}: axis {axis}: {error}") from None
    if not fits:
        raise LogError(f"{path}: no voltage steps in the log ({' and '.join(v for _, v in AXES.values())} are 0 "
                       "throughout)")
    return fits


def _check_sequence_numbers(seq: np.ndarray, lines: np.ndarray, path) -> None:
    """Refuse a logged rig_seq that is not a telemetry frame's 16-bit sequence number; -1
    (the bridge's value before the first telemetry) and empty cells are allowed: then the
    rig's timestamps order the samples."""
    from ip3d.hardware_io.log import LogError

    bad = np.flatnonzero(np.isfinite(seq) & (seq != -1) & ((seq < 0) | (seq > 65535) | (seq != np.round(seq))))
    if len(bad):
        raise LogError(f"{path}: line {lines[bad[0]]}: rig_seq {seq[bad[0]]:.9g} is not a 16-bit sequence number "
                       "(an integer 0 to 65535)")


def _check_time_order(log: dict, name: str, path) -> None:
    """Refuse samples out of time order (the exact discretization needs dt > 0)."""
    from ip3d.hardware_io.log import LogError

    finite = np.flatnonzero(np.isfinite(log["time"]))
    t = log["time"][finite]
    back = np.flatnonzero(np.diff(t) <= 0)
    if len(back):
        k = back[0]
        first, second = finite[k], finite[k + 1]
        raise LogError(f"{path}: line {log['line'][second]}: {name} {t[k + 1]:.9g} s is not after the "
                       f"{t[k]:.9g} s of line {log['line'][first]}: the samples must be in time order")


def run_identify(args) -> int:
    """The ``ip3d identify LOG`` command: exit 2 for a log that cannot give a fit, 1 for a
    fit that failed, 0 with the fits printed."""
    from ip3d.hardware_io.log import LogError, read_log

    try:
        fits = identify_log(read_log(args.log))
    except LogError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except IdentifyError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    for axis, fit in fits.items():
        print(f"{axis}: {axis}'' = -{fit.a:.4f} {axis}' + {fit.b:.4f} V{axis}   (a_{axis} = {fit.a:.4f} 1/s, "
              f"b_{axis} = {fit.b:.4f} m/(s2.V); position residual {fit.rms_m * 1e3:.3f} mm RMS over {fit.samples} samples"
              + (f", {fit.restarts} restarts after lost telemetry" if fit.restarts else "") + ")")
    return 0
