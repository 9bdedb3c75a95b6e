"""The cart identification of `ip3d identify` on synthetic telemetry with known a and b.

The virtual-rig test (test_hardware) runs it end to end in real time; these take the
timing out: the rig's packets are generated exactly, then some are lost as a loaded
bridge loses them, which is what made the real-time fit drift before the sequence
numbers were used.
"""
import numpy as np
import pytest

from ip3d.hardware_io.identify import identify_log

A, B = 22.0, 0.55
COUNTS_PER_M = 20000.0
PROGRAM = [(0.2, 3.0), (0.7, -2.0), (1.2, 4.0), (1.7, 0.0), (2.2, -3.0)]


def rig_packets(seed=0, duration=2.8, counts_per_m=COUNTS_PER_M):
    """One packet per rig step (about 1 ms, jittered): time, quantized x, applied voltage."""
    rng = np.random.default_rng(seed)
    t, x, v = 0.0, 0.0, 0.0
    rows = []
    while t < duration:
        voltage = 0.0
        for start, value in PROGRAM:
            if t >= start:
                voltage = value
        dt = 1e-3 * rng.uniform(0.8, 1.6)
        e = np.exp(-A * dt)
        g = (1 - e) / A
        x += v * g + (B / A) * voltage * (dt - g)
        v = e * v + (B / A) * (1 - e) * voltage
        t += dt
        # the packet at the end of a step reports the voltage applied over that step
        rows.append((t, round(x * counts_per_m) / counts_per_m, voltage))
    return np.array(rows)


def as_log(packets, seq):
    time, x, voltage = packets.T
    return {"time": time + 1e-4, "rig_time": time, "rig_seq": seq.astype(float) % 65536,
            "x_m": x, "y_m": np.zeros_like(x), "Vx_applied": voltage, "Vy_applied": np.zeros_like(x)}


def lose_around_steps(packets, seq_start=0):
    """Drop the packets near every voltage change (the bridge was late just then), and
    log one packet twice; numbers start near the 16-bit wrap to exercise the unwrap."""
    seq = np.arange(len(packets)) + seq_start
    changes = np.flatnonzero(np.diff(packets[:, 2]) != 0) + 1
    lost = np.zeros(len(packets), dtype=bool)
    for index in changes:
        lost[index - 1:index + 3] = True  # a 4 ms stall covering the change
    keep = ~lost
    rows, numbers = packets[keep], seq[keep]
    rows = np.insert(rows, 100, rows[100], axis=0)  # logged twice: two cycles saw one packet
    numbers = np.insert(numbers, 100, numbers[100])
    return rows, numbers


def test_exact_packets_give_a_and_b():
    packets = rig_packets()
    fit = identify_log(as_log(packets, np.arange(len(packets))))["x"]
    assert fit.a == pytest.approx(A, rel=2e-3) and fit.b == pytest.approx(B, rel=2e-3)
    assert fit.restarts == 0


def test_packets_lost_at_the_voltage_changes_do_not_bias_the_fit():
    # unquantized positions: the fit with restarts is exact (the model is the rig's)
    rows, numbers = lose_around_steps(rig_packets(counts_per_m=1e12), seq_start=65536 - 700)
    fit = identify_log(as_log(rows, numbers))["x"]
    assert fit.restarts == len(PROGRAM)  # one unknown interval per voltage change
    assert fit.a == pytest.approx(A, rel=1e-8) and fit.b == pytest.approx(B, rel=1e-8)


@pytest.mark.parametrize("seed", range(3))
def test_lost_packets_with_50_um_encoders(seed):
    # with the virtual rig's encoder resolution the losses cost accuracy (measured 0.1 to
    # 0.25 %), far from the 3 % bias they cause without the sequence numbers
    rows, numbers = lose_around_steps(rig_packets(seed))
    fit = identify_log(as_log(rows, numbers))["x"]
    assert fit.a == pytest.approx(A, rel=5e-3) and fit.b == pytest.approx(B, rel=5e-3)


def test_without_sequence_numbers_the_same_losses_bias_the_fit():
    # the reason for logging rig_seq: the fit cannot see the lost intervals without it
    rows, numbers = lose_around_steps(rig_packets())
    log = as_log(rows, numbers)
    del log["rig_seq"]
    fit = identify_log(log)["x"]
    assert fit.restarts == 0
    assert abs(fit.a / A - 1) > 0.02
