"""What a controller sees (control.md): [controller].road, [measurement], the sensors, the observer, the belief."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from mpc.closed_loop import simulate_closed_loop
from mpc.estimator import EstimatorConfig, FrictionEstimator, ObservedState, SlipObserver
from mpc.measurement import BeliefPrior, MeasurementSpec, Road, Sensors, parse_measurement
from tiremodel import Profile, Tire
from scenarios.cli import main
from tiremodel.errors import ParameterError
from tiremodel.runner import build_simulator, simulate
from scenarios.format import parse_scenario

from test_cli import dump_toml

ROOT = Path(__file__).resolve().parent.parent / "scenarios"
NOISE = {"wheel_speed_noise": "0.02 rad/s", "vehicle_speed_noise": "0.05 m/s", "acceleration_noise": "0.05 m/s^2"}


def _data(name: str, stop: str = "0.4 s") -> dict:
    with open(ROOT / name, "rb") as fh:
        d = tomllib.load(fh)
    d["simulation"]["stop_time"] = stop
    d.pop("expect", None)
    return d


BAD = [
    ("controller", "road", "guess", "controller.road"),
    ("controller", "road", 1, "controller.road"),
    ("controller", "initial_mu_static", 0.5, "controller.initial_mu_static"),  # below the kinetic 0.7
    ("controller", "initial_mu_kinetic", -0.1, "controller.initial_mu_kinetic"),
    ("controller", "initial_mu_static", "fast", "controller.initial_mu_static"),
    ("controller", "probe_interval", "0 s", "controller.probe_interval"),
    ("controller", "probe_interval", "3 m", "controller.probe_interval"),
    ("controller", "road_model", "x", "controller.road_model"),
    ("measurement", "wheel_speed_noise", "-0.1 rad/s", "measurement.wheel_speed_noise"),
    ("measurement", "vehicle_speed_noise", "1 rad/s", "measurement.vehicle_speed_noise"),
    ("measurement", "acceleration_noise", "nan", "measurement.acceleration_noise"),
    ("measurement", "seed", 1.5, "measurement.seed"),
    ("measurement", "seed", "7", "measurement.seed"),
    ("measurement", "seed", True, "measurement.seed"),
    ("measurement", "seed", -1, "measurement.seed"),
    ("measurement", "noise", 0.1, "measurement.noise"),
    # beyond any sensor (it overflowed the noise draws, silently)
    ("measurement", "wheel_speed_noise", "1.7e308 rad/s", "measurement.wheel_speed_noise: '1.7e308 rad/s' is beyond"),
    ("measurement", "acceleration_noise", "1e5 m/s^2", "measurement.acceleration_noise"),
    # the belief's ceiling: the error names the key the file has (it named an internal max_mu)
    ("controller", "initial_mu_static", 1.5, "controller.initial_mu_static: 1.5 must be below 1.5"),
]


@pytest.mark.parametrize("ctype", ["mpc_high", "pi"])
@pytest.mark.parametrize("section, key, value, named", BAD, ids=[f"{b[0]}.{b[1]}={b[2]!r}" for b in BAD])
def test_bad_controller_and_measurement_values_are_one_line_errors_exit_2(tmp_path, capsys, ctype, section, key,
                                                                          value, named):
    d = _data(f"traction/launch_snow_{ctype}.toml")
    d.setdefault(section, {})[key] = value
    path = tmp_path / "bad.toml"
    path.write_text(dump_toml(d))
    out = tmp_path / "r.csv"
    assert main(["simulate", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and named in err[0], err
    assert "Traceback" not in err[0]


def test_measurement_spec_rules():
    assert not MeasurementSpec().noisy and MeasurementSpec(acceleration_noise=0.1).noisy
    with pytest.raises(ParameterError):
        MeasurementSpec(wheel_speed_noise=-1.0)
    assert parse_measurement({"seed": 2.0}, "f.toml").seed == 2  # a whole number, written as a float
    assert type(parse_measurement({"seed": 2.0}, "f.toml").seed) is int
    assert parse_measurement({"wheel_speed_noise": "1 rpm"}, "f").wheel_speed_noise == pytest.approx(2 * np.pi / 60)
    assert Road.parse(" Known ") is Road.KNOWN
    with pytest.raises(ParameterError):
        BeliefPrior(0.5, 0.6)


def test_measurement_without_a_controller_is_ignored_with_a_warning():
    d = _data("traction/launch_snow_none.toml")
    plain = simulate(parse_scenario(d, "test"))
    d["measurement"] = dict(NOISE, seed=3)
    scn = parse_scenario(d, "test")
    assert any("[measurement] is ignored" in w for w in scn.warnings)
    np.testing.assert_array_equal(simulate(scn).V_x, plain.V_x)


def _noisy_run(seed: int):
    d = _data("braking/abs_dry_mpc_low.toml", "0.6 s")
    d["simulation"].pop("stop_when")
    d["measurement"] = dict(NOISE, seed=seed)
    return simulate_closed_loop(parse_scenario(d, "test"))[0]


def test_noise_is_reproducible_from_the_seed():
    a, b, c = _noisy_run(0), _noisy_run(0), _noisy_run(1)
    for name in ("T", "V_x", "mu_s_est", "mu_k_est"):
        np.testing.assert_array_equal(a.signals[name], b.signals[name])
    assert not np.array_equal(a.T, c.T)


@pytest.mark.parametrize("name", ["traction/launch_snow_none.toml", "braking/abs_dry_none.toml",
                                  "traction/onto_ice_none.toml"])
def test_sensed_acceleration_is_the_hubs_dV_dt(name):
    """The a_x the simulator hands a controller against a finite difference of the simulated V_x."""
    d = _data(name, "1.0 s")
    d["simulation"].pop("stop_when", None)
    scn = parse_scenario(d, "test")
    sensed: dict[float, float] = {}
    demand = scn.inputs["T"]

    def recorder(t: float, plant: dict[str, float]) -> float:  # passes the demand through, notes a_x
        sensed[round(t, 9)] = plant["a_x"]
        return float(demand.value(t))

    res = build_simulator(scn).run(scn.initial, scn.inputs, scn.stop_time, scn.output_step, controller=recorder,
                                   sample_time=0.007)
    dVdt = np.gradient(res.V_x, res.t)
    rows = [i for i in range(5, len(res) - 5) if round(res.t[i], 9) in sensed
            and np.all(res.mode[i - 2:i + 3] == res.mode[i]) and np.all(res.T[i - 2:i + 3] == res.T[i])]
    assert len(rows) > 50
    for i in rows:
        assert sensed[round(res.t[i], 9)] == pytest.approx(dVdt[i], abs=2e-3)


def test_only_the_oracle_reads_the_road():
    d = _data("traction/onto_ice_mpc_high.toml")
    scn = parse_scenario(d, "test")
    plant = {"V_x": 15.0, "Omega": 50.0, "x": 60.0, "tire_mode": 0.0, "brake": 1.0, "T": 300.0, "a_x": 0.4}
    for road in Road:
        meas = Sensors(Tire(scn.tire), scn.vehicle, scn.inputs, MeasurementSpec(), road).measure(0.5, plant)
        assert meas.demand == 300.0 and meas.Omega == 50.0 and meas.V_x == 15.0
        if road is Road.KNOWN:
            assert (meas.mu_s, meas.mu_k) == pytest.approx((0.1, 0.08)) and meas.N > 0
        else:
            assert meas.mu_s is None and meas.mu_k is None and meas.N is None


def _estimator(prior=(0.9, 0.7)) -> FrictionEstimator:
    d = _data("traction/launch_snow_mpc_high.toml")
    scn = parse_scenario(d, "test")
    obs = SlipObserver(Tire(scn.tire), scn.vehicle, MeasurementSpec(), 0.01)
    return FrictionEstimator(obs, EstimatorConfig(BeliefPrior(*prior)))


def test_estimator_learns_mu_k_at_once_and_brackets_mu_s():
    est = _estimator()
    N0 = est.observer.N0
    # rolling at 0.25 N, then a breakaway under 0.35 N on a road of mu_k = 0.2
    for k in range(5):
        b = est.update(0.01 * k, ObservedState(1.0, 3.0, 0.25 * N0, 0.25 * N0, False), 0.0)
    assert b.lo == pytest.approx(0.25) and b.mu_k == 0.7  # the prior's mu_k: nothing slipped yet
    b = est.update(0.05, ObservedState(1.0, 4.0, 0.2 * N0, 0.35 * N0, True, True), 0.0)
    # the upper bound: what it broke away at, and at most max_static_ratio (1.6) x the mu_k just learned
    assert b.mu_k == pytest.approx(0.2) and b.hi == pytest.approx(0.32) and b.lo == pytest.approx(0.25)
    assert b.mu_s == pytest.approx(0.285) and b.ask == pytest.approx(0.285)  # the middle: a bisection
    # it holds the middle: the bracket halves
    b = est.update(0.06, ObservedState(1.0, 3.0, 0.285 * N0, 0.285 * N0, False), 0.0)
    b = est.update(0.07, ObservedState(1.0, 3.0, 0.285 * N0, 0.285 * N0, False), 0.0)
    assert b.lo == pytest.approx(0.285) and b.hi == pytest.approx(0.32)
    assert est.breakaways == 1


def test_estimator_restarts_when_the_road_gets_worse():
    est = _estimator()
    N0 = est.observer.N0
    for k in range(5):
        est.update(0.01 * k, ObservedState(1.0, 3.0, 0.6 * N0, 0.6 * N0, False), 0.0)
    b = est.update(0.05, ObservedState(1.0, 4.0, 0.08 * N0, 0.6 * N0, True, True), 0.0)  # ice, under the same force
    assert b.mu_k == pytest.approx(0.08) and b.lo == pytest.approx(0.08) and b.hi == pytest.approx(1.6 * 0.08)
    assert b.ask < 0.6


def test_estimator_probes_after_the_interval_and_doubles_while_the_tire_holds():
    est = _estimator()
    N0 = est.observer.N0
    est.update(0.0, ObservedState(1.0, 3.0, 0.29 * N0, 0.29 * N0, False), 0.0)
    est.update(0.01, ObservedState(1.0, 3.0, 0.29 * N0, 0.29 * N0, False), 0.0)
    est.update(0.02, ObservedState(1.0, 4.0, 0.2 * N0, 0.295 * N0, True, True), 0.0)  # a narrow bracket
    asks = []
    t = 0.03
    ask = 0.29
    while t < 1.0:
        b = est.update(t, ObservedState(1.0, 3.0, ask * N0, ask * N0, False), 0.0)
        asks.append((t, b.ask))
        ask = b.ask  # the controller asks it and the tire holds (the road got better)
        t += 0.01
    before = [a for tt, a in asks if tt < 0.02 + 0.5 - 1e-9]
    assert max(before) <= 0.295  # held at the bracket until probe_interval
    after = [a for tt, a in asks if tt > 0.6]
    assert after[-1] > 1.0  # then asked for more, faster and faster
    ratios = np.diff(np.log([a for tt, a in asks if tt > 0.53]))[:4]
    assert np.all(np.diff(ratios) > 0)


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("belief", [(1.2, 1.0), (0.3, 0.2)], ids=["too_high", "too_low"])
def test_abs_on_noisy_sensors_stops_within_7_percent_whatever_the_seed(seed, belief):
    d = _data("braking/abs_dry_mpc_high_noise.toml", "12 s")
    d["controller"].update(initial_mu_static=belief[0], initial_mu_kinetic=belief[1])
    d["measurement"]["seed"] = seed
    res = simulate_closed_loop(parse_scenario(d, "test"))[0]
    ideal = 25.0**2 / (2 * 0.9 * 9.80665)
    assert ideal <= res.x[-1] <= 1.07 * ideal


def test_baseline_cycle_dumps_on_slip_and_reapplies_below_the_breakaway_torque():
    from mpc.baseline import CycleConfig, SlipCycleController

    ctl = SlipCycleController(0.3, 400.0, 0.01, CycleConfig(dump_fraction=0.5, reapply_fraction=0.9,
                                                             reapply_rate=0.5, ramp_doubling=0.1))
    M = (0.9, 0.7)
    assert ctl(0.0, V_x=10.0, Omega=33.0, demand=-3000.0, M=M) == -3000.0  # apply: the demand
    T = ctl(0.01, V_x=10.0, Omega=20.0, demand=-3000.0, M=M, slipping=True)  # dump
    assert T == pytest.approx(-0.5 * 0.3 * 0.7 * 400.0 * 9.80665) and ctl.T_break == 3000.0
    T = ctl(0.02, V_x=10.0, Omega=33.0, demand=-3000.0, M=M)  # back in traction: reapply at 0.9 x 3000
    assert T == pytest.approx(-2700.0)
    ramp = [ctl(0.03 + 0.01 * k, V_x=10.0, Omega=33.0, demand=-3000.0, M=M) for k in range(30)]
    steps = -np.diff([-2700.0, *ramp])
    assert np.all(ramp[-1] == -3000.0) and np.all(np.asarray(ramp) <= 0) and np.all(np.asarray(ramp) >= -3000.0)
    assert steps[3] > steps[0]  # the ramp's rate grows while the tire holds
    assert ctl(0.5, V_x=10.0, Omega=33.0, demand=200.0, M=M) == 200.0  # never beyond nor against the demand


@pytest.mark.parametrize("v_s", [-0.8, -0.2, 0.3, 1.5])
def test_mpc_recovery_torque_closes_the_slip_in_one_sample(v_s):
    """While slipping, dv_s/dt = K*(F_req(T) - sigma*F_k); the recovery torque makes v_s + dt*dv_s/dt = 0."""
    from mpc.traction import MPCConfig, TractionMPC
    from tiremodel import QuarterCar, TireParameters, VehicleParameters
    from tiremodel.options import FrictionModel

    tire = Tire(TireParameters(friction_model=FrictionModel.SIGNAL))
    veh = VehicleParameters(mass=400.0, wheel_inertia=1.2)
    ctl = TractionMPC(tire, veh, MPCConfig(horizon=5))
    V, N, M = 15.0, veh.mass * 9.80665, (0.9, 0.7)
    Omega = (V + v_s) / tire.params.tire_radius
    T = ctl.recovery_torque(V, Omega, N, M)
    car = QuarterCar(tire, veh)
    F = np.sign(v_s) * 0.7 * N
    K = 1 / veh.mass + tire.params.tire_radius**2 / veh.wheel_inertia
    assert v_s + 0.01 * K * (float(car.traction_force_required(V, T, N)) - F) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("name", ["traction/launch_snow_mpc_high.toml", "traction/launch_snow_pi.toml"])
def test_no_estimating_controller_is_told_the_grade(name):
    # control.md: the vehicle's own parameters, never the grade: the same sensor readings give the same torques
    # on any slope (the MPC learnt mu_k*cos(angle) on a 10 % grade, which its sensors cannot tell from the
    # slope's force). (The oracle is handed the true N, m*g*cos(angle), and no grade either.)
    from mpc.closed_loop import build_controller

    def torques(grade: float) -> list[float]:
        d = _data(name)
        d["vehicle"]["grade"] = grade
        loop = build_controller(parse_scenario(d, name))[0]
        out = []
        for k in range(12):  # rolling away from rest at 1 m/s^2, the same readings whatever the slope
            V = 0.01 * k
            out.append(loop(0.01 * k, {"Omega": V / 0.31, "V_x": V, "x": 0.5 * V * 0.01 * k, "a_x": 1.0, "N": 3900.0,
                                       "T": 500.0}))
        return out

    flat = torques(0.0)
    assert torques(0.1) == flat
    assert torques(-0.1) == flat


@pytest.mark.parametrize("model, mu_k", [
    ({}, 0.7),  # fixed: the tire's own coefficients are the road
    ({"friction_model": "Table lookup kinetic friction coefficient", "slip_vector": [0.0, 0.1, 1.0],
      "kinetic_friction_coefficient_vector": [0.1, 0.8, 0.6]}, 0.8 + (0.6 - 0.8) * (0.2 - 0.1) / 0.9),
])
def test_the_oracle_is_handed_the_road_the_tire_has(model, mu_k):
    # it was handed 0 and 0 unless the road came as physical signals: the PI oracle dumped its brake to nothing
    from tiremodel.parameters import TireParameters
    from tiremodel.plants import VehicleParameters

    params = TireParameters.from_mapping({"static_friction_coefficient": 0.9, "kinetic_friction_coefficient": 0.7,
                                          "tire_radius": 0.3, **model}, warn=False)
    sensors = Sensors(Tire(params), VehicleParameters(), {"N": Profile.constant(3900.0)}, MeasurementSpec(),
                      Road.KNOWN)
    # sliding at 20 % relative slip (V_x = 10 m/s, r*Omega = 8 m/s)
    meas = sensors.measure(0.0, {"V_x": 10.0, "Omega": 8.0 / 0.3, "x": 0.0, "a_x": -5.0})
    assert (meas.N, meas.mu_s) == (3900.0, 0.9)
    assert meas.mu_k == pytest.approx(mu_k, rel=1e-12)


@pytest.mark.parametrize("road", ["estimated", "known"])  # (the oracle has the same slip observer)
@pytest.mark.parametrize("section, key, value, named", [
    ("vehicle", "grade", 0.05, "vehicle.grade: the controller is not told the grade"),
    ("tire", "enable_compliance", True, "tire.enable_compliance: the controller's slip observer"),
])
def test_a_controller_beyond_its_design_is_warned_of(tmp_path, capsys, section, key, value, named, road):
    d = _data("traction/launch_snow_pi.toml", stop="0.05 s")
    d["controller"]["road"] = road
    path = tmp_path / "limit.toml"
    path.write_text(dump_toml(d))
    assert main(["simulate", str(path), "--out", str(tmp_path / "r.csv")]) == 0
    assert "warning" not in capsys.readouterr().err
    d[section][key] = value
    path.write_text(dump_toml(d))
    assert main(["simulate", str(path), "--out", str(tmp_path / "r.csv")]) == 0
    warnings = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("warning: ")]
    assert len(warnings) == 1 and warnings[0].startswith(f"warning: {path}: {named}"), warnings


@pytest.mark.parametrize("grade", [-0.1, 0.1])
def test_on_a_slope_the_belief_is_the_road_s(grade):
    # the grade withheld, the slope's force is taken at the first sample (it was read as road force: 0.099 uphill,
    # no breakaway ever seen downhill); control.md's band after the first breakaway holds
    d = _data("traction/launch_snow_mpc_high.toml", stop="1.5 s")
    d["vehicle"]["grade"] = grade
    res, summary = simulate_closed_loop(parse_scenario(d, "slope.toml"))
    belief = summary["belief"]
    assert belief["breakaways"] >= 1
    assert abs(belief["mu_k_est"] - 0.2 * math.cos(math.atan(grade))) <= 0.02
    assert abs(belief["mu_s_est"] - 0.3 * math.cos(math.atan(grade))) <= 0.03


def test_the_first_sample_measures_the_settled_initial_state():
    # at t0 the controller was handed a_x of the state vector's defaults (the brake holding the wheel): a car
    # rolling from rest down a 10 % slope read a_x = 0; it reads the slope's pull, as the plant has it
    d = _data("traction/launch_snow_mpc_high.toml", stop="0.02 s")
    d["vehicle"]["grade"] = 0.1
    d.pop("controller")
    d.pop("measurement", None)
    scn = parse_scenario(d, "slope.toml")
    seen = []
    build_simulator(scn).run(scn.initial, scn.inputs, scn.stop_time, scn.output_step,
                             controller=lambda t, m: seen.append(m) or 0.0, sample_time=0.01)
    m, J, r = 400.0, 1.2, 0.31
    assert seen[0]["a_x"] == pytest.approx(-9.80665 * math.sin(math.atan(0.1)) * m / (m + J / r**2), rel=1e-9)


@pytest.mark.parametrize("grade", [0.0, 0.1])
def test_a_car_at_rest_under_a_brake_is_held_from_t0_in_closed_loop_as_open(grade):
    # the baseline passes the driver's demand through until a breakaway: its run is the open loop's. Settling t0
    # before the first sample (for its measurement) once left the brake unapplied at t0: F_x -3.2 kN at rest
    d = _data("traction/launch_snow_pi.toml", stop="0.05 s")
    d["input"]["torque"] = "-1000 N*m"
    d["vehicle"]["grade"] = grade
    closed, _ = simulate_closed_loop(parse_scenario(d, "rest.toml"))
    d.pop("controller")
    d.pop("measurement", None)
    open_loop = simulate(parse_scenario(d, "rest.toml"))
    for c in ("T", "brake"):
        np.testing.assert_array_equal(closed.signals[c], open_loop.signals[c], err_msg=c)
    for c in ("F_x", "V_x"):  # (the samples restart IDAS: round-off)
        np.testing.assert_allclose(closed.signals[c], open_loop.signals[c], rtol=1e-9, atol=1e-9, err_msg=c)
