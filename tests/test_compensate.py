"""The Eq. 13–14 feedforward law and the classic inverse, in the closed loop."""

import numpy as np
import pytest

from jawgauge.control.compensate import (
    CompensatorConfig,
    InverseCompensator,
    NoCompensation,
    OracleCompensator,
    make_compensator,
)
from jawgauge.control.effects import Effect
from jawgauge.control.evaluate import cycle_bounds, cycle_errors
from jawgauge.control.features import FeatureConfig
from jawgauge.control.plant import PlantConfig, simulate_plant
from jawgauge.control.profiles import motion_profile

WIDTH = 6.0


@pytest.fixture(scope="module")
def play_plant():
    """A clean, stiff instrument with a pure play of WIDTH degrees."""
    return PlantConfig.clean(effects=(Effect("backlash", WIDTH),))


def _mae(cfg, controller, profile="sine", cycles=5, f=1.0):
    t, e = motion_profile(profile, duration_s=cycles / f, frequency_hz=f)
    r = simulate_plant(t, e, cfg, rng=np.random.default_rng(0), controller=controller)
    b = cycle_bounds(t, e)
    return cycle_errors(t, e, t, r.jaw_angle_deg, b, warmup_cycles=1)["overall"], r


def test_no_compensation_passes_the_expected_angle():
    c = NoCompensation()
    c.reset()
    assert c.step(0, 0.0, 12.5, 0.0, 0.0) == 12.5


def test_inverse_adds_half_the_width_in_the_direction_of_motion():
    c = InverseCompensator(4.0)
    c.reset()
    e = [0.0, 1.0, 2.0, 1.5, 1.0, 1.0]
    out = [c.step(k, k * 1e-3, v, 0.0, 0.0) for k, v in enumerate(e)]
    assert out == [0.0, 3.0, 4.0, -0.5, -1.0, -1.0]  # a pause keeps the last direction


def test_uncompensated_error_is_half_the_play(play_plant):
    mae, _ = _mae(play_plant, None)
    # jaw = motor ∓ w/2 while engaged; the crossing of the play adds a little
    assert WIDTH / 2 * 0.9 < mae < WIDTH / 2 * 1.3


def test_oracle_law_measures_the_play_and_holds_half_of_it(play_plant):
    # a prior 10 % off (as from training data): the measured plays correct it
    c = OracleCompensator(FeatureConfig(), CompensatorConfig(), prior_play_deg=1.1 * WIDTH)
    mae, r = _mae(play_plant, c)
    plays = np.array(c.play_log_deg)
    # the encoder measures the play to its quantum plus the motor's travel in one tick
    assert np.median(plays) == pytest.approx(WIDTH, abs=0.25)
    assert c.play_deg == pytest.approx(WIDTH, abs=0.25)
    none, _ = _mae(play_plant, None)
    assert 1 - mae / none > 0.9, (mae, none)


def test_oracle_law_on_the_seed_instrument_beats_no_compensation_by_90_percent():
    cfg = PlantConfig.seed_instrument()
    c = make_compensator("oracle", width_deg=7.5)
    mae, _ = _mae(cfg, c, cycles=4, f=0.47)
    none, _ = _mae(cfg, None, cycles=4, f=0.47)
    assert 1 - mae / none > 0.9, (mae, none)


def test_a_detector_that_never_sees_engagement_cannot_run_away(play_plant):
    class Blind(OracleCompensator):
        def stage_at(self, k, row, direction):
            return 0

    c = Blind(FeatureConfig(), CompensatorConfig(max_play_deg=10.0))
    _, r = _mae(play_plant, c, cycles=3)
    assert np.max(np.abs(r.command_deg - r.expected_deg)) <= 5.0 + 1e-9


def test_make_compensator_checks_its_inputs():
    with pytest.raises(ValueError):
        make_compensator("svm")
    with pytest.raises(ValueError):
        make_compensator("inverse")
    with pytest.raises(ValueError):
        make_compensator("magic")
    with pytest.raises(ValueError):
        CompensatorConfig(gap_gain=0)


def test_speed_and_direction_aware_bias_correction_of_the_measured_plays():
    # a detector that answers 1° early at 200 °/s and on time at 100 °/s in +,
    # and 0.5° late at every speed in −: each stroke is corrected by its own bias
    curve = {1: ([100.0, 200.0], [0.0, -1.0]), -1: ([150.0], [0.5])}
    c = OracleCompensator(FeatureConfig(), CompensatorConfig(), prior_play_deg=WIDTH, play_bias_curve=curve)
    assert c.detection_bias_deg(150.0, 1) == pytest.approx(-0.5)  # interpolated
    assert c.detection_bias_deg(400.0, 1) == pytest.approx(-1.0)  # held beyond the ends
    assert c.detection_bias_deg(-50.0, -1) == pytest.approx(0.5)  # |θ̇m|, one knot: constant
    assert c.detection_bias_deg(150.0, 0) == pytest.approx(0.0)  # no curve for "both": the constant (0)
    # alternating strokes whose raw travels differ by direction (bimodal): one
    # constant bias leaves the median on one mode, the per-direction curve on WIDTH
    for _ in range(3):
        c.accept_play(WIDTH - 1.0, 200.0, 1)
        c.accept_play(WIDTH + 0.5, 120.0, -1)
    assert c.play_deg == pytest.approx(WIDTH, abs=1e-12)
    assert c.play_log_deg[:2] == [WIDTH - 1.0, WIDTH + 0.5]  # the log keeps the raw travel
    constant = OracleCompensator(FeatureConfig(), CompensatorConfig(), prior_play_deg=WIDTH, play_bias_deg=-0.25)
    for _ in range(3):
        constant.accept_play(WIDTH - 1.0, 200.0, 1)
        constant.accept_play(WIDTH + 0.5, 120.0, -1)
    assert abs(constant.play_deg - WIDTH) >= 0.5


def test_bias_curve_is_validated():
    for bad in (([1.0, 1.0], [0.0, 0.0]), ([1.0, 2.0], [0.0]), ([1.0, float("nan")], [0.0, 0.0]), {2: ([1.0], [0.0])}):
        with pytest.raises(ValueError):
            OracleCompensator(FeatureConfig(), CompensatorConfig(), play_bias_curve=bad)


def test_adaptive_law_follows_a_growing_play_where_the_fixed_inverse_cannot():
    """The play grows by 30 % over the run: the law's measured play follows it, the inverse keeps the trained width."""
    from dataclasses import replace

    cycles, f = 6, 0.47
    grow = replace(PlantConfig.seed_instrument(), clearance_growth_per_s=0.30 * f / cycles)
    trained_width = 7.5  # the engagement travel identified on the constant seed instrument (5.8° clearance + stretch)
    law = make_compensator("oracle", width_deg=trained_width)
    mae_law, r = _mae(grow, law, cycles=cycles, f=f)
    mae_inv, _ = _mae(grow, InverseCompensator(trained_width), cycles=cycles, f=f)
    none, _ = _mae(grow, None, cycles=cycles, f=f)
    assert r.clearance_deg[-1] == pytest.approx(1.3 * 5.8, rel=0.01)
    # the plays of the last cycle (measured 80–100 % into the run) are wider than the trained one
    # by 80–100 % of the clearance's growth, up to the encoder's and the detection's 0.3°
    growth = r.clearance_deg[-1] - r.clearance_deg[0]
    assert 0.8 * growth - 0.3 < np.median(law.play_log_deg[-2:]) - trained_width < growth + 0.3
    # a fixed inverse leaves half the growth on every late stroke; the law does not
    assert 1 - mae_law / none > 1 - mae_inv / none + 0.03, (mae_law, mae_inv, none)
    # and with the play as trained, the fixed inverse is the better one (it needs no detection)
    const = PlantConfig.seed_instrument()
    assert _mae(const, InverseCompensator(trained_width), cycles=4, f=f)[0] < _mae(const, make_compensator("oracle", width_deg=trained_width), cycles=4, f=f)[0]
