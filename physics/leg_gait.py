"""The AMOS II leg's joint commands: the CPG gait's TC, CTr and FTi trajectories and the servos'
first-order lag that the joints follow (`terrainest.physics.leg.HexapodLeg`)."""

from __future__ import annotations

import math

import numpy as np

from terrainest.physics.cpg import GAITS, so2_run, swing_threshold
from terrainest.physics.leg_contact import LegGeometry, foot_drop

STAND_RAMP = 1.0  # s over which a standing leg takes up its share of the weight
SHARE_RAMP = 0.05  # swing elevation (0..1) over which the weight passes to the other legs

def _servo_response(command: np.ndarray, idx: np.ndarray, t: np.ndarray, update_rate: float,
                    lag: float) -> np.ndarray:
    """First-order servo ``lag * y' + y = u`` driven by the held commands `command` (per update).

    ``idx[k]`` is the update in force at time ``t[k]``; the servo starts settled on the first
    command. Exact for a zero-order-hold input.
    """
    decay = math.exp(-1.0 / (update_rate * lag))
    start = np.empty(len(command))  # servo output at the start of every update interval
    start[0] = command[0]
    for k in range(1, len(command)):
        start[k] = command[k - 1] + (start[k - 1] - command[k - 1]) * decay
    since = t - idx / update_rate
    return command[idx] + (start[idx] - command[idx]) * np.exp(-since / lag)


def _gait_trajectory(gait: str, duration: float, step: float, update_rate: float,
                     gait_jitter: float, geometry: type[LegGeometry],
                     rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Joint commands and servo angles on the integration grid ``k * step``, k = 0..n."""
    n = int(round(duration / step)) + 2
    t = np.arange(n) * step
    spec = GAITS[gait]
    if spec is None:  # standing: stance pose, no swing
        zeros = np.zeros(n)
        swing = zeros
        tc = np.full(n, geometry.tc_mid)
        motor = np.full(n, -1.0)
        amp = np.ones(n)
    else:
        threshold = swing_threshold(spec.mi, spec.duty_factor)
        n_upd = int(math.ceil(duration * update_rate)) + 3
        warm = int(rng.integers(60, 60 + int(math.ceil(update_rate * 3))))  # random start phase
        out, _ = so2_run(n_upd + warm, spec.mi, mi_jitter=gait_jitter, random_state=rng)
        out = out[warm:]
        o1, o2 = out[:, 0], out[:, 1]
        top = float(np.max(out[:, 0]))
        sw_lin = np.clip((o1 - threshold) / max(top - threshold, 1e-9), 0.0, 1.0)
        sw_cmd = sw_lin
        # per-cycle swing amplitude jitter (a cycle starts at an upward crossing of o1)
        cycle = np.concatenate([[0], np.cumsum((o1[:-1] < 0) & (o1[1:] >= 0))])
        amp_cycle = 1.0 + 0.5 * gait_jitter * rng.standard_normal(int(cycle[-1]) + 1)
        amp_upd = np.clip(amp_cycle[cycle], 0.5, 1.5)
        # zero-order hold of the controller's commands, then the servo's first-order lag
        # (solved exactly: within an update interval the command is constant)
        idx = np.minimum((t * update_rate).astype(int), len(o1) - 1)
        motor = 2.0 * sw_cmd[idx] - 1.0
        swing = _servo_response(sw_cmd * amp_upd, idx, t, update_rate, geometry.servo_lag)
        tc = _servo_response(geometry.tc_mid + geometry.tc_amplitude * o2, idx, t, update_rate,
                             geometry.servo_lag)
        amp = amp_upd[idx]
    ctr = geometry.ctr_stance + geometry.ctr_swing * swing
    fti = geometry.fti_stance - geometry.fti_swing * swing
    drop = foot_drop(ctr, fti, geometry)
    drop_dot = np.gradient(drop, step)
    # the other legs take this leg's share of the weight as it lifts; standing, the leg
    # takes its share slowly over the first second (quasi-static loading)
    if spec is None:
        share = 0.5 - 0.5 * np.cos(np.pi * np.clip(t / STAND_RAMP, 0.0, 1.0))
    else:
        share = np.clip(1.0 - swing / SHARE_RAMP, 0.0, 1.0)
    # steps: a new footprint from every swing apex on (the foot is high then)
    lifted = swing > 0.5 * np.maximum(amp, 0.5)
    starts = np.flatnonzero(lifted[1:] & ~lifted[:-1]) + 1
    step_index = np.zeros(n, dtype=np.int64)
    step_index[starts] = 1
    step_index = np.cumsum(step_index)
    return {"t": t, "tc": tc, "ctr": ctr, "fti": fti, "motor": motor, "drop": drop,
            "drop_dot": drop_dot, "share": share, "step_index": step_index, "swing": swing}
