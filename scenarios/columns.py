"""Every column of every CSV file the tool writes: its unit, what it is and the function that computes it.

The README's "Columns" section is :func:`markdown` of this table
(``python -m scenarios.columns`` prints it); a test checks that every column
any command writes has its entry here, and that the README shows the table as
it is. One name has one meaning across the files: the hybrid tire's ``mode``
appears only where the hybrid model ran (RESULT.csv, TRAJ.hybrid.csv); the
optimal plan's classification of its smooth slip is ``slip_region``.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Column", "FILES", "markdown"]


@dataclass(frozen=True)
class Column:
    """One CSV column: its name, SI unit (``1`` dimensionless, ``-`` a label), definition and computing function."""

    name: str
    unit: str
    definition: str
    source: str


_SIM = "tiremodel.hybrid.HybridSimulator.run"
_RESULT = (
    Column("t", "s", "time of the row: the [simulation] output_step grid and the stop (TRAJ.csv: the plan's "
           "collocation points, finer where it changes)", _SIM),
    Column("x", "m", "distance travelled by the hub, integral of V_x", "tiremodel.plants.QuarterCar (state x)"),
    Column("V_x", "m/s", "hub (vehicle) speed, positive forward", "tiremodel.plants.QuarterCar (state V_x)"),
    Column("Omega", "rad/s", "axle angular velocity, positive rolling forward", "tiremodel.plants (state Omega)"),
    Column("S", "1 or rad/s", "slip output: relative -v_s/max(|V_x|, v_tol) [1], or absolute -v_s/r [rad/s], "
           "as slip_friction_parameterization says", "tiremodel.tire.Tire.slip"),
    Column("F_x", "N", "road force on the tire, positive forward (the static law in traction, mu_k*N slipping)",
           "tiremodel.plants (output F_x)"),
    Column("F_rr", "N", "rolling resistance force", "tiremodel.tire.Tire.rolling_resistance"),
    Column("N", "N", "normal force", "tiremodel.profiles.Profile.value ([vehicle] or [rig] normal_force)"),
    Column("mu_s", "1", "static friction coefficient in effect", "tiremodel.tire.Tire.friction_coefficients"),
    Column("mu_k", "1", "kinetic friction coefficient in effect (the table's at the row's slip)",
           "tiremodel.tire.Tire.friction_coefficients"),
    Column("mode", "-", "hybrid tire state: 0 traction, 1 slipping with v_s > 0, -1 slipping with v_s < 0",
           "tiremodel.hybrid (mode machine)"),
    Column("T", "N*m", "axle torque actually applied (the demand, or the brake's holding torque, or the "
           "controller's; for optimize's TRAJ.csv the optimal torque)", "tiremodel.plants (output T)"),
    Column("u", "m", "tread deflection (only with enable_compliance)", "tiremodel.plants (state u)"),
    Column("Omega_t", "rad/s", "tread ring angular velocity (only with enable_inertia)",
           "tiremodel.plants (state Omega_t)"),
    Column("v_s", "m/s", "slip velocity r*Omega_t - V_x (the axle's Omega without compliance)",
           "tiremodel.tire.Tire.slip"),
    Column("F_s", "N", "static friction limit mu_s*N", "tiremodel.tire.Tire.friction_limits"),
    Column("F_k", "N", "kinetic friction force magnitude mu_k*N", "tiremodel.tire.Tire.friction_limits"),
    Column("brake", "-", "friction brake: 1 wheel turning forward, -1 backward, 0 held by the brake",
           "tiremodel.plants (brake mode)"),
)
_TRAJ = tuple(
    Column("slip_region", "-", "the smooth plan's slip: 0 while |v_s| <= v_traction_threshold, else the sign of "
           "v_s (not a hybrid state)", "mpc.braking.BrakingProblem._solution")
    if c.name == "mode" else Column(c.name, c.unit, c.definition, "mpc.braking.BrakingProblem.outputs (smooth model)")
    for c in _RESULT if c.name not in ("u", "Omega_t", "brake")
)
_EVENTS = (
    Column("t", "s", "time of the mode change", "tiremodel.hybrid (zero-crossing event)"),
    Column("from_mode", "-", "mode before (0, 1, -1 as RESULT.csv's mode)", "tiremodel.results.Event"),
    Column("to_mode", "-", "mode after", "tiremodel.results.Event"),
    Column("reason", "-", "what triggered it: breakaway, lock, slip reversal, ...", "tiremodel.results.Event"),
)
_EXPECT = "scenarios.expect.FIGURES"
_SWEEP = (
    Column("case", "-", "0-based index of the case in the grid's Cartesian product, first key slowest",
           "scenarios.sweep.plan_sweep"),
    Column("<section.key>", "as given", "one column per swept key: the value as given on --grid",
           "scenarios.grid.parse_grid"),
    Column("status", "-", "pass (every [expect] bound met, or none), fail, error (the case's solver failed)",
           "scenarios.sweep.case_row"),
    Column("stopping_distance", "m", "distance to the stop; empty if the run did not stop", _EXPECT),
    Column("stopping_time", "s", "time to the stop; empty if the run did not stop", _EXPECT),
    Column("mean_acceleration", "m/s^2", "(V_x(end) - V_x(0)) / duration", _EXPECT),
    Column("max_abs_slip", "1 or rad/s", "largest |S| over the run", _EXPECT),
    Column("traction_fraction", "1", "share of output rows in traction (mode 0)", _EXPECT),
    Column("final_speed", "m/s", "V_x at the end", _EXPECT),
    Column("v0", "m/s", "initial speed (optimal control)", "mpc.braking.BrakingProblem"),
    Column("mu_s", "1", "static coefficient at the start (optimal control)",
           "mpc.braking.BrakingProblem.coefficients_at_start"),
    Column("mu_k", "1", "kinetic coefficient of a locked wheel at the start (optimal control)",
           "mpc.braking.BrakingProblem.coefficients_at_start"),
    Column("plan_stopping_distance", "m", "the optimal plan's stopping distance on the smooth model",
           "mpc.braking.BrakingProblem.solve"),
    Column("plan_stopping_time", "s", "the optimal plan's stopping time on the smooth model",
           "mpc.braking.BrakingProblem.solve"),
    Column("ideal_distance", "m", "v0^2/(2*mu_s*g)", "mpc.braking.BrakingProblem"),
    Column("locked_wheel_distance", "m", "v0^2/(2*mu_k*g)", "mpc.braking.BrakingProblem"),
    Column("over_ideal_percent", "%", "the hybrid replay's stopping distance over the ideal",
           "scenarios.sweep.case_row"),
    Column("ipopt_iterations", "1", "IPOPT iterations over every grid of the optimal control problem",
           "mpc.braking.BrakingProblem.solve"),
    Column("solve_time", "s", "IPOPT's time over every grid", "mpc.braking.BrakingProblem.solve"),
    Column("wall_time", "s", "the case's wall time in its worker", "scenarios.sweep.case_row"),
    Column("road", "-", "what a controller was told of the road: estimated, or known (the oracle's bound, labelled "
           "so); empty without a controller", "scenarios.sweep.case_row"),
    Column("message", "-", "the error of a case with status error (after \"bad input: \" or \"solver failure: \"), "
           "or its failed bounds",
           "scenarios.sweep.case_row"),
)

FILES: dict[str, tuple[Column, ...]] = {
    "RESULT.csv": _RESULT,
    "EVENTS.csv": _EVENTS,
    "TRAJ.csv": _TRAJ,
    "TRAJ.hybrid.csv": _RESULT,
    "RESULTS.csv": _SWEEP,
}
"""Each file the tool writes (``simulate --out``, ``--events``, ``optimize --out`` and its hybrid replay,
``sweep --out``; ``run --report`` writes RESULT.csv, EVENTS.csv and the plan's TRAJ.csv per scenario)
and its columns, in order."""


def markdown() -> str:
    """The table as Markdown, one section per file (the README's "Columns")."""
    out = []
    for name, cols in FILES.items():
        if name == "TRAJ.hybrid.csv":
            out.append("`TRAJ.hybrid.csv`: the columns of RESULT.csv (the plan played on the hybrid plant).\n")
            continue
        out.append(f"`{name}`\n\n| column | unit | definition | computed by |\n|---|---|---|---|")
        out.extend(f"| `{c.name}` | {c.unit} | {c.definition} | `{c.source}` |" for c in cols)
        out.append("")
    return "\n".join(out)


if __name__ == "__main__":  # pragma: no cover
    print(markdown())
