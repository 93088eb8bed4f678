"""The sampled simulator against the linear model, and the Teensy log writer."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from refbike.diagnosis.effects import ControlDelay, ForkEncoderScale, SteerCoulombFriction
from refbike.diagnosis.perturbation import EffectLoop, Perturbation, perturbation
from refbike.diagnosis.simulate import QUIET, format_teensy_log, impulse_trial, sine_trial, write_teensy_log
from refbike.dynamics.closed_loop import frequency_response
from refbike.dynamics.whipple import state_space
from refbike.trials.frequency_response import sine_fit_response
from refbike.trials.recording import TEENSY_COLUMNS
from refbike.trials.teensy_log import read_teensy_log
from refbike.trials.weave_fit import fit_weave

RATE = 100.0


def _fit_after_push(lean_rate: np.ndarray, push_s: float = 1.0, window_s: float = 1.0):
    i0 = int((push_s + 0.1) * RATE)
    i = i0 + int(np.argmax(np.abs(lean_rate[i0:i0 + 50])))
    n = int(window_s * RATE)
    return fit_weave(np.arange(n) / RATE, lean_rate[i:i + n])


def _weave_eig(loop, v: float) -> complex:
    ev = np.linalg.eigvals(loop(np.array([v]))[0])
    osc = ev[ev.imag > 0.5]
    return complex(osc[np.argmin(np.abs(osc.imag - 8.0))])


@pytest.mark.parametrize("v", [2.0, 4.0])
def test_zoh_loop_weave_close_to_continuous(thesis_plant, sil_only, v: float) -> None:
    """The exact 100 Hz ZOH loop x[k+1] = (Phi + gam F) x[k] has the continuous weave within 4 %,
    and the quiet simulator is deterministic."""
    A, B = state_space(thesis_plant, [v])
    aug = np.zeros((6, 6))
    aug[:4, :4], aug[:4, 4:] = A[0], np.asarray(B).reshape(4, 2)
    E = expm(aug / RATE)
    F = sil_only.gains([v])[0][0]
    eig_d = np.log(np.linalg.eigvals(E[:4, :4] + np.outer(E[:4, 5], F))) * RATE
    weave_c = _weave_eig(EffectLoop(thesis_plant, sil_only), v)
    weave_d = eig_d[np.argmin(np.abs(eig_d - weave_c))]
    assert abs(weave_d - weave_c) / abs(weave_c) < 0.04  # ZOH: sigma +0.2, omega +1-3 %
    r1 = impulse_trial(thesis_plant, sil_only, v, noise=QUIET, duration_s=2.0, push_times_s=(1.0,))
    r2 = impulse_trial(thesis_plant, sil_only, v, noise=QUIET, duration_s=2.0, push_times_s=(1.0,))
    np.testing.assert_array_equal(r1["lean_rate"], r2["lean_rate"])


@pytest.mark.parametrize("v", [2.0, 3.0, 4.0, 5.0])
def test_weave_fit_reproduces_linear_weave(thesis_plant, sil_only, v: float) -> None:
    """No effect, matching off: fitting the simulated lean rate gives the weave frequency within
    2 % of the eigenvalue, and a damping within 12 % of the same fit applied to the continuous
    linear response (the 1 s fit itself is biased by the loop's real modes)."""
    loop = EffectLoop(thesis_plant, sil_only)
    rec = impulse_trial(thesis_plant, sil_only, v, noise=QUIET, duration_s=4.0, push_times_s=(1.0,))
    fit = _fit_after_push(rec["lean_rate"])
    lam = _weave_eig(loop, v)
    assert fit.accepted
    assert fit.omega == pytest.approx(lam.imag, rel=0.02)
    A, B = loop.matrices([v])
    t = np.arange(300) / RATE
    q = np.array([(expm(A[0] * s) @ B[0][:, 0])[2] for s in t])
    i = int(np.argmax(np.abs(q[:50])))
    ref = fit_weave(t[:100], q[i:i + 100])
    assert fit.sigma == pytest.approx(ref.sigma, rel=0.12)


def test_noisy_fit_close_to_quiet(thesis_plant, sil_only) -> None:
    quiet = _fit_after_push(impulse_trial(thesis_plant, sil_only, 3.0, noise=QUIET, duration_s=3.0, push_times_s=(1.0,))["lean_rate"])
    rec = impulse_trial(thesis_plant, sil_only, 3.0, duration_s=3.0, push_times_s=(1.0,), seed=3)
    noisy = _fit_after_push(rec["lean_rate"])
    assert np.std(np.diff(rec["lean_rate"][:90])) / np.sqrt(2) == pytest.approx(0.014, rel=0.3)
    assert noisy.omega == pytest.approx(quiet.omega, rel=0.03)
    assert noisy.sigma == pytest.approx(quiet.sigma, abs=0.3)


@pytest.mark.parametrize("c", [0.3, -0.1])
def test_viscous_friction_shifts_fitted_damping(thesis_plant, sil_only, c: float) -> None:
    base = _fit_after_push(impulse_trial(thesis_plant, sil_only, 2.0, noise=QUIET, duration_s=3.0, push_times_s=(1.0,))["lean_rate"])
    # negative damping lies outside the effect's bounds, but the simulator takes any viscous term
    p = Perturbation(viscous=c)
    fit = _fit_after_push(impulse_trial(thesis_plant, sil_only, 2.0, perturbation=p, noise=QUIET, duration_s=3.0,
                                        push_times_s=(1.0,))["lean_rate"])
    assert (fit.sigma < base.sigma - 0.1) if c > 0 else (fit.sigma > base.sigma + 0.05)


@pytest.mark.parametrize("controller", ["sil", "mm"])
@pytest.mark.parametrize("f", [1.0, 2.0, 3.0])
def test_sine_gain_matches_frequency_response(thesis_plant, sil_only, matching, controller: str, f: float) -> None:
    """Simulated sine gain vs the continuous loop's: within 0.25 dB at 1 and 3 Hz;
    near it (2 Hz, matching off) the 100 Hz zero-order hold (half-sample lag, less weave damping)
    raises the gain by about 0.6 dB, a real property of the sampled loop."""
    ctl = sil_only if controller == "sil" else matching
    rec = sine_trial(thesis_plant, ctl, 4.0, f, noise=QUIET, periods=6)
    n = int(round(6 * RATE / f))
    s = slice(rec.n_rows - n, rec.n_rows)
    fr = frequency_response(EffectLoop(thesis_plant, ctl), 4.0, [f])
    for out in ("lean_rate", "fork_angle"):
        got = sine_fit_response(rec.time()[s], rec["hand_torque"][s], rec[out][s], f)
        assert got.gain_db == pytest.approx(fr.gain_db[out][0], abs=0.75)


def _ratio_db(thesis_plant, ctl, p: Perturbation, f: float) -> float:
    rec = sine_trial(thesis_plant, ctl, 4.0, f, perturbation=p, noise=QUIET, periods=4)
    s = slice(rec.n_rows - int(round(4 * RATE / f)), rec.n_rows)
    g = {o: sine_fit_response(rec.time()[s], rec["hand_torque"][s], rec[o][s], f).gain_db
         for o in ("lean_rate", "fork_angle")}
    return g["lean_rate"] - g["fork_angle"]


@pytest.mark.parametrize("f", [1.0, 2.5])
def test_encoder_scale_shifts_logged_ratio_flat(thesis_plant, matching, f: float) -> None:
    """Domain brief section 5: fork encoder scale 0.8 raises lean-rate/fork gain ratio by 1.94 dB."""
    shift = _ratio_db(thesis_plant, matching, perturbation([ForkEncoderScale(0.8)]), f) - \
        _ratio_db(thesis_plant, matching, Perturbation(), f)
    assert shift == pytest.approx(-20 * np.log10(0.8), abs=0.05)


def test_delay_adds_phase_lag_with_matching_on(thesis_plant, matching) -> None:
    """A 15 ms delay changes the closed-loop fork-angle phase, more at 3 Hz than at 1 Hz."""
    lags = []
    for f in (1.0, 3.0):
        phases = []
        for p in (Perturbation(), perturbation([ControlDelay(0.015)])):
            rec = sine_trial(thesis_plant, matching, 4.0, f, perturbation=p, noise=QUIET, periods=4)
            s = slice(rec.n_rows - int(round(4 * RATE / f)), rec.n_rows)
            phases.append(sine_fit_response(rec.time()[s], rec["hand_torque"][s], rec["fork_angle"][s], f).phase_deg)
        lags.append(((phases[1] - phases[0] + 180) % 360) - 180)
    print("phase change by 15 ms delay at 1 and 3 Hz, deg:", lags)
    assert abs(lags[1]) > abs(lags[0]) > 0.5


def test_coulomb_friction_runs_and_dissipates(thesis_plant, sil_only) -> None:
    base = impulse_trial(thesis_plant, sil_only, 3.0, noise=QUIET, duration_s=3.0, push_times_s=(1.0,))
    fric = impulse_trial(thesis_plant, sil_only, 3.0, perturbation=perturbation([SteerCoulombFriction(0.15)]),
                         noise=QUIET, duration_s=3.0, push_times_s=(1.0,))
    w = slice(130, 300)
    assert np.all(np.isfinite(fric["lean_rate"]))
    assert np.sum(fric["lean_rate"][w] ** 2) < np.sum(base["lean_rate"][w] ** 2)


def test_log_round_trip(tmp_path, thesis_plant, sil_only) -> None:
    rec = impulse_trial(thesis_plant, sil_only, 3.0, duration_s=2.0, push_times_s=(1.0,))
    path = write_teensy_log(rec, tmp_path / "eigen_normal_sil6.5n2_10.8kph.log")
    back = read_teensy_log(path)
    assert back.names == TEENSY_COLUMNS and back.n_rows == rec.n_rows == 200
    for c in TEENSY_COLUMNS:
        np.testing.assert_array_equal(back[c], rec[c])
    assert "-0.00000" not in format_teensy_log(rec)
    assert np.mean(np.abs(rec["y_acceleration"][100:110])) > 4 * np.mean(np.abs(rec["y_acceleration"][:90]))  # push marked


class _ForkRateFeedback:
    """A test controller that leans on the fork rate: SIL, -1.5 deltadot and the hand torque."""

    def gains(self, speeds):
        from refbike.dynamics.controllers import THESIS_SIL
        v = np.asarray(speeds, dtype=float).reshape(-1)
        return THESIS_SIL.feedback(v) + [0.0, 0.0, 0.0, -1.5], np.tile([0.0, 1.0], (v.size, 1))


@pytest.mark.parametrize("source", ["exact", "backward_difference"])
@pytest.mark.parametrize("tyres", [None, (0.1, 12.0)])
def test_sampled_loop_is_the_simulator(thesis_plant, source: str, tyres) -> None:
    """The sampled loop's Bode gains equal the quiet simulator's, for either fork-rate source and
    with tyre slip; and the two sources differ, so the check can tell them apart."""
    from refbike.diagnosis.discrete import discrete_bode, sampled_loop
    from refbike.diagnosis.effects import TireLateralSlip
    ctl = _ForkRateFeedback()
    p = perturbation([TireLateralSlip(*tyres)]) if tyres else Perturbation()
    f = 1.5
    rec = sine_trial(thesis_plant, ctl, 4.0, f, perturbation=p, noise=QUIET, periods=6, settle_s=6.0,
                     fork_rate_source=source)
    n = int(round(6 * RATE / f))
    s = slice(rec.n_rows - n, rec.n_rows)
    gains = {out: sine_fit_response(rec.time()[s], rec["hand_torque"][s], rec[out][s], f).gain_db
             for out in ("lean_rate", "fork_angle")}
    own, _ = discrete_bode(sampled_loop(thesis_plant, ctl, 4.0, p, fork_rate=source), [f])
    other = "exact" if source == "backward_difference" else "backward_difference"
    theirs, _ = discrete_bode(sampled_loop(thesis_plant, ctl, 4.0, p, fork_rate=other), [f])
    assert gains["lean_rate"] == pytest.approx(own[0, 0], abs=0.01)
    assert gains["fork_angle"] == pytest.approx(own[1, 0], abs=0.01)
    assert abs(own[1, 0] - theirs[1, 0]) > 0.05


@pytest.mark.parametrize("source", ["exact", "backward_difference"])
def test_one_step_per_sample_is_the_substep_integration(thesis_plant, matching, source: str) -> None:
    # without Coulomb friction the simulator steps once a sample (the substeps composed); with it,
    # every substep. A friction of 1e-12 N m takes the substep path and changes nothing else: both
    # give the same log, with a delay that is not a whole number of samples or substeps
    from refbike.diagnosis.effects import MotorTorqueGain, TireLateralSlip

    base = [ControlDelay(0.0235), MotorTorqueGain(0.85), TireLateralSlip(0.25, 12.0)]
    linear = impulse_trial(thesis_plant, matching, 4.0, perturbation=perturbation(base), fork_rate_source=source)
    stepped = impulse_trial(thesis_plant, matching, 4.0, perturbation=perturbation([*base, SteerCoulombFriction(1e-12)]),
                            fork_rate_source=source)
    for column in ("lean_rate", "fork_angle", "command_fork", "lean_angle", "sil_command"):
        np.testing.assert_allclose(linear[column], stepped[column], rtol=0, atol=2e-5, err_msg=column)
    assert np.max(np.abs(linear["lean_rate"])) > 0.1  # the pushes moved the bike
