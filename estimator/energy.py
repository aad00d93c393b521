"""Chapter 3's power budget (thesis tables 3.1-3.6, eq. 3.2-3.11, section 3.7), from its formulas.

Pure logic: values in, values out; every input is a named constant below with its thesis
reference and units. Where the chapter's printed figures disagree with its own formulas,
:func:`disagreements` computes both and, where one exists, the input that explains the gap.

Notes on reading the thesis:

* Table 3.1 prints ``L_P = 13.57 Nm``; it is a length, 13.57 cm: ``L_P m_P g`` = 20.84 N m is
  the holding torque at 90° of section 3.5.
* Eq. 3.8's conservative factor ``η_fr`` has no printed value; table 3.3's 4.94 A follows
  with ``η_fr = 1``.
* Eq. 3.11 needs the CMG charge in Ah: table 3.5's 35.23 mAh = 0.03523 Ah.
* "Nominal conditions" (table 3.1): climbing the 15° slope at 10 rad/s for the whole time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hardware import rover as hw

G_M_S2 = 9.81  # gravity, m/s² (value that gives table 3.4's 20.84 N m)

# --- Table 3.1: rover data, coefficients, pendulum motor data, goals -------------------------
M_SHELL_KG = 6.74  # M_S, shell + differential + electronics mass, kg
M_PENDULUM_KG = 15.65  # m_P, pendulum mass, kg
A_COM_M = 0.0914  # a, barycenter position of the spherical robot, m
L_PENDULUM_M = 0.1357  # L_P, barycenter distance of the pendulum, m (printed "13.57Nm")
ETA_DIFFERENTIAL = hw.ETA_DIFFERENTIAL  # η_D, differential box efficiency
ETA_BELT = hw.ETA_BELT  # η_B, belt efficiency
ETA_GEARHEAD = hw.ETA_GEARHEAD  # η_G, gearhead efficiency
ETA_MOTOR = hw.MOTOR_EFFICIENCY  # η_M, pendulum motor efficiency
KT_NM_PER_A = hw.MOTOR_KT_NM_PER_A  # k_T, torque constant, N m/A (30.2 mNm/A)
KV_RPM_PER_V = hw.MOTOR_KV_RPM_PER_V  # k_V, speed constant, rpm/V
RA_OHM = hw.MOTOR_RA_OHM  # R_a, terminal resistance, Ω
R_SPHERE_M = hw.SHELL_RADIUS_M  # R_S, sphere radius, m
H_STEP_M = 0.10  # h, maximum step height, m
OMEGA_SPHERE_RAD_S = 10.0  # ω, nominal rolling speed, rad/s
ALPHA_SLOPE_DEG = 15.0  # α, nominal slope angle, deg
T_NOMINAL_H = 1.0  # T, operation time in nominal conditions, h

# --- Section 3.3 / table 3.2: plain ---------------------------------------------------------
GEAR_RATIO = hw.GEAR_RATIO  # gearhead ratio 81:1 (section 3.3)
THETA_PLAIN_DEG = 15.0  # θ, imposed pendulum angle on the plain, deg (table 3.2)

# --- Section 3.4 / table 3.3: slope ---------------------------------------------------------
ETA_FR = 1.0  # η_fr of eq. 3.8 (not printed; 1.0 reproduces table 3.3's 4.94 A)

# --- Section 3.5 / table 3.4: step climbing -------------------------------------------------
THETA_STEP_DEG = 90.0  # pendulum raised to 90° before the CMG manoeuvre (section 3.5)
TAU_G_MAX_THESIS_NM = 25.42  # max gyroscopic torque after the design review, N m (section 3.5)
SPIN_CURRENT_A = 4.12  # CMG spinning motor current (Maxon tool, fig. 3.3), A
SPIN_VOLTAGE_V = 12.42  # CMG spinning motor voltage (fig. 3.3), V
TILT_CURRENT_A = 0.40  # CMG tilting (stepper) motor current, always energised, A

# --- Section 3.6.1 / table 3.5: CMG manoeuvre timing ----------------------------------------
T_SPINUP_S = 16.0  # spinning motors to steady-state speed, s
T_LIFT_S = 3.0  # pendulum elevation and stabilisation, s
T_TILT_S = 1.0  # 90° CMG rotation at 15 rpm, s

# --- Section 3.6 / eq. 3.11: mission mix -----------------------------------------------------
PLAIN_FRACTION = 0.75  # trade-off: 45 min plain, 15 min slope per hour
N_STEPS = 5  # minimum number of CMG steps per mission
N_GROUPS = 2  # the leading 2 of eq. 3.11: two pendulum motors, two CMG groups

# --- Section 3.7: battery ---------------------------------------------------------------------
PACK_VOLTAGE_V = 28.8  # MaxAmps Li-ion 5000 8S1P, V
PACK_CAPACITY_AH = 5.0  # per pack, Ah
N_PACKS = 2  # in parallel
PACK_EFFICIENCY = 0.85  # useful / nominal capacity

# --- Figures as printed in chapter 3 (the spec) -----------------------------------------------
THESIS: dict[str, float] = {
    "motor_speed_rpm": 7735.0,  # section 3.3
    "plain_current_a": 1.80,  # table 3.2
    "plain_voltage_v": 24.89,  # table 3.2
    "slope_theta_eq_deg": 45.0,  # table 3.3
    "slope_current_a": 4.94,  # table 3.3
    "slope_voltage_v": 24.40,  # table 3.3
    "step_torque_no_cmg_nm": 20.84,  # table 3.4
    "step_torque_cmg_nm": 46.26,  # table 3.4
    "step_current_no_cmg_a": 6.98,  # table 3.4
    "step_current_cmg_a": 15.50,  # table 3.4
    "tau_g_max_nm": 25.42,  # section 3.5 (eq. 3.9)
    "maneuver_time_s": 20.0,  # section 3.6.1
    "charge_spinning_mah": 22.89,  # table 3.5
    "charge_tilting_mah": 2.22,  # table 3.5
    "charge_pendulum_no_cmg_mah": 5.82,  # table 3.5
    "charge_pendulum_cmg_mah": 4.30,  # table 3.5
    "cmg_maneuver_mah": 35.23,  # table 3.5
    "capacity_1h_ah": 3.34,  # table 3.6
    "useful_pack_ah": 4.25,  # section 3.7
    "endurance_mission_min": 78.0,  # section 3.7
    "steps_in_1h": 17.0,  # section 3.7
    "endurance_nominal_min": 48.0,  # section 3.7 ("about 48 minutes")
}


@dataclass(frozen=True)
class OperatingPoint:
    """One pendulum motor's working point (eq. 3.3-3.6)."""

    pendulum_torque_nm: float  # τ_P at the differential output (both motors), N m
    pendulum_power_w: float  # P_P = τ_P ω, W
    motor_power_w: float  # P_M, output power of one motor, W
    motor_speed_rad_s: float  # ω_M, rad/s
    motor_torque_nm: float  # τ_M, effective motor torque, N m
    current_a: float  # I = τ_M / k_T, A
    back_emf_v: float  # ω_M / k_V, V
    voltage_v: float  # V = ω_M / k_V + R_a I, V


def chain_efficiency() -> float:
    """η_D η_B η_G (eq. 3.4), dimensionless."""
    return ETA_DIFFERENTIAL * ETA_BELT * ETA_GEARHEAD


def pendulum_torque(theta_rad: float, factor: float = 1.0) -> float:
    """τ_P = factor · L_P m_P g sin θ (eq. 3.2, and 3.8 with ``factor`` = η_fr), N m."""
    return factor * L_PENDULUM_M * M_PENDULUM_KG * G_M_S2 * math.sin(theta_rad)


def slope_equilibrium_angle(
    alpha_rad: float, r_m: float = R_SPHERE_M, a_m: float = A_COM_M
) -> float:
    """θ_eq = asin(R_S / a · sin α) (eq. 3.7), rad; raises ValueError beyond the reachable slope."""
    s = r_m / a_m * math.sin(alpha_rad)
    if abs(s) > 1.0:
        raise ValueError(
            f"slope of {math.degrees(alpha_rad):.1f} deg is beyond reach (sin θ = {s:.3f})"
        )
    return math.asin(s)


def motor_operating_point(
    tau_p_nm: float, omega_sphere_rad_s: float, eta_motor: float = ETA_MOTOR
) -> OperatingPoint:
    """Motor current and voltage for pendulum torque ``tau_p_nm`` (N m) at sphere speed
    ``omega_sphere_rad_s`` (rad/s), eq. 3.3-3.6. At standstill the power path of eq. 3.3 is 0/0,
    so the torque path τ_M = τ_P / (2 N η_D η_B η_G η_M) is used; the two agree for ω > 0."""
    omega_m = GEAR_RATIO * omega_sphere_rad_s
    p_p = tau_p_nm * omega_sphere_rad_s
    p_m = p_p / (N_GROUPS * chain_efficiency())
    tau_m = tau_p_nm / (N_GROUPS * GEAR_RATIO * chain_efficiency() * eta_motor)
    current = tau_m / KT_NM_PER_A
    back_emf = omega_m / (KV_RPM_PER_V * 2.0 * math.pi / 60.0)
    return OperatingPoint(
        pendulum_torque_nm=tau_p_nm,
        pendulum_power_w=p_p,
        motor_power_w=p_m,
        motor_speed_rad_s=omega_m,
        motor_torque_nm=tau_m,
        current_a=current,
        back_emf_v=back_emf,
        voltage_v=back_emf + RA_OHM * current,
    )


def plain_point() -> OperatingPoint:
    """Table 3.2: θ = 15° on the plain at 10 rad/s."""
    return motor_operating_point(pendulum_torque(math.radians(THETA_PLAIN_DEG)), OMEGA_SPHERE_RAD_S)


def slope_point() -> OperatingPoint:
    """Table 3.3: the 15° slope at 10 rad/s (eq. 3.7-3.8)."""
    theta = slope_equilibrium_angle(math.radians(ALPHA_SLOPE_DEG))
    return motor_operating_point(pendulum_torque(theta, ETA_FR), OMEGA_SPHERE_RAD_S)


def tau_g_max(r_m: float = R_SPHERE_M, h_m: float = H_STEP_M, a_m: float = A_COM_M) -> float:
    """τ_G,max = (√(2 R h − h²) − a) M_tot g (eq. 3.9), N m."""
    return (math.sqrt(2.0 * r_m * h_m - h_m**2) - a_m) * (M_SHELL_KG + M_PENDULUM_KG) * G_M_S2


def step_points(tau_g_nm: float = TAU_G_MAX_THESIS_NM) -> tuple[OperatingPoint, OperatingPoint]:
    """Table 3.4: holding the pendulum at 90° without and with the CMG torque ``tau_g_nm``
    (N m) added at the differential output (46.26 = 20.84 + 25.42)."""
    hold = pendulum_torque(math.radians(THETA_STEP_DEG))
    return motor_operating_point(hold, 0.0), motor_operating_point(hold + tau_g_nm, 0.0)


def charge_mah(time_s: float, current_a: float) -> float:
    """Charge of a constant current ``current_a`` (A) over ``time_s`` (s), mAh."""
    return time_s * current_a / 3.6


def maneuver_charges(i_hold_a: float, i_cmg_a: float) -> dict[str, float]:
    """Table 3.5: charges (mAh) of one CMG group and one pendulum motor for one step, from the
    pendulum currents without / with CMG (A); keys as in :data:`THESIS`, plus the total."""
    t_total = T_SPINUP_S + T_LIFT_S + T_TILT_S
    rows = {
        "charge_spinning_mah": charge_mah(t_total, SPIN_CURRENT_A),
        "charge_tilting_mah": charge_mah(t_total, TILT_CURRENT_A),
        "charge_pendulum_no_cmg_mah": charge_mah(T_LIFT_S, i_hold_a),
        "charge_pendulum_cmg_mah": charge_mah(T_TILT_S, i_cmg_a),
    }
    rows["cmg_maneuver_mah"] = sum(rows.values())
    return rows


def capacity_eq311(
    i_plane_a: float, i_slope_a: float, q_cmg_ah: float, t_h: float, n_steps: float
) -> float:
    """C = 2 (I_plane 0.75 t + I_slope 0.25 t + I_tilting t + Q_CMG N) (eq. 3.11 as printed), Ah."""
    per_hour = i_plane_a * PLAIN_FRACTION + i_slope_a * (1.0 - PLAIN_FRACTION) + TILT_CURRENT_A
    return N_GROUPS * (per_hour * t_h + q_cmg_ah * n_steps)


def capacity_thesis_accounting(
    i_plane_a: float, i_slope_a: float, q_cmg_ah: float, t_h: float, n_steps: float
) -> float:
    """Eq. 3.11 with the 2 on the CMG term only (one pendulum and one tilting motor, both CMG
    groups): the accounting that reproduces table 3.6's 3.34 Ah, Ah."""
    per_hour = i_plane_a * PLAIN_FRACTION + i_slope_a * (1.0 - PLAIN_FRACTION) + TILT_CURRENT_A
    return per_hour * t_h + N_GROUPS * q_cmg_ah * n_steps


def useful_capacity_ah(n_packs: int = N_PACKS) -> float:
    """Useful capacity of ``n_packs`` packs in parallel (section 3.7), Ah."""
    return n_packs * PACK_CAPACITY_AH * PACK_EFFICIENCY


def mission_endurance_h(capacity_ah: float, at_1h_ah: float, at_0h_ah: float) -> float:
    """Hours until ``capacity_ah`` is spent by a budget linear in t that costs ``at_1h_ah`` for
    1 h and ``at_0h_ah`` for 0 h (the fixed CMG steps), h."""
    return (capacity_ah - at_0h_ah) / (at_1h_ah - at_0h_ah)


def steps_in(capacity_ah: float, at_0_steps_ah: float, per_step_ah: float) -> int:
    """Whole steps that fit in ``capacity_ah`` after ``at_0_steps_ah`` of driving (Ah)."""
    return math.floor((capacity_ah - at_0_steps_ah) / per_step_ah)


def endurance_nominal_min(i_slope_a: float, capacity_ah: float | None = None) -> float:
    """Minutes at nominal conditions (15° slope, 10 rad/s, tilting motors energised), both
    pendulum motors and both tilting motors on ``capacity_ah`` (default: both packs), min."""
    cap = useful_capacity_ah() if capacity_ah is None else capacity_ah
    return 60.0 * cap / (N_GROUPS * (i_slope_a + TILT_CURRENT_A))


def budget() -> dict[str, float]:
    """Every chapter-3 figure from the formulas above, keyed as in :data:`THESIS` (units in the
    key). Mission figures use eq. 3.11 as printed and both packs' useful capacity."""
    plain, slope = plain_point(), slope_point()
    hold, cmg = step_points()
    charges = maneuver_charges(hold.current_a, cmg.current_a)
    q_ah = charges["cmg_maneuver_mah"] / 1000.0
    cap = useful_capacity_ah()
    c_1h = capacity_eq311(plain.current_a, slope.current_a, q_ah, T_NOMINAL_H, N_STEPS)
    c_0h = capacity_eq311(plain.current_a, slope.current_a, q_ah, 0.0, N_STEPS)
    c_no_steps = capacity_eq311(plain.current_a, slope.current_a, q_ah, T_NOMINAL_H, 0)
    return {
        "motor_speed_rpm": plain.motor_speed_rad_s * 60.0 / (2.0 * math.pi),
        "plain_current_a": plain.current_a,
        "plain_voltage_v": plain.voltage_v,
        "slope_theta_eq_deg": math.degrees(slope_equilibrium_angle(math.radians(ALPHA_SLOPE_DEG))),
        "slope_current_a": slope.current_a,
        "slope_voltage_v": slope.voltage_v,
        "step_torque_no_cmg_nm": hold.pendulum_torque_nm,
        "step_torque_cmg_nm": cmg.pendulum_torque_nm,
        "step_current_no_cmg_a": hold.current_a,
        "step_current_cmg_a": cmg.current_a,
        "tau_g_max_nm": tau_g_max(),
        "maneuver_time_s": T_SPINUP_S + T_LIFT_S + T_TILT_S,
        **charges,
        "capacity_1h_ah": c_1h,
        "useful_pack_ah": useful_capacity_ah(1),
        "endurance_mission_min": 60.0 * mission_endurance_h(cap, c_1h, c_0h),
        "steps_in_1h": float(steps_in(cap, c_no_steps, N_GROUPS * q_ah)),
        "endurance_nominal_min": endurance_nominal_min(slope.current_a),
    }


@dataclass(frozen=True)
class Disagreement:
    """A printed figure that its formula does not give, with the input that explains the gap."""

    key: str  # key in THESIS / budget()
    thesis: float  # printed value (units in the key)
    formula: float  # value from the chapter's formula and inputs
    explained: float | None  # value with the explaining input, None if not found
    explanation: str


def disagreements(b: dict[str, float] | None = None) -> list[Disagreement]:
    """The figures of chapter 3 that disagree with its formulas by more than 1 %."""
    b = budget() if b is None else b
    slope, plain = slope_point(), plain_point()
    q_ah = b["cmg_maneuver_mah"] / 1000.0
    args = (plain.current_a, slope.current_a, q_ah)
    acc_1h = capacity_thesis_accounting(*args, T_NOMINAL_H, N_STEPS)
    acc_0h = capacity_thesis_accounting(*args, 0.0, N_STEPS)
    acc_no_steps = capacity_thesis_accounting(*args, T_NOMINAL_H, 0)
    one_pack = useful_capacity_ah(1)
    out = [
        Disagreement(
            "slope_voltage_v",
            THESIS["slope_voltage_v"],
            b["slope_voltage_v"],
            slope.back_emf_v,
            "table 3.3 prints the back-EMF ω_M/k_V only: eq. 3.6's R_a·I term "
            f"({RA_OHM * slope.current_a:.2f} V at {slope.current_a:.2f} A) is left out; "
            f"still below the {PACK_VOLTAGE_V} V pack",
        ),
        Disagreement(
            "capacity_1h_ah",
            THESIS["capacity_1h_ah"],
            b["capacity_1h_ah"],
            acc_1h,
            "eq. 3.11's factor 2 is applied to the CMG term only (one pendulum motor and "
            "one tilting motor, both CMG groups)",
        ),
        Disagreement(
            "endurance_mission_min",
            THESIS["endurance_mission_min"],
            b["endurance_mission_min"],
            60.0 * mission_endurance_h(one_pack, acc_1h, acc_0h),
            f"the 3.34-Ah accounting (N = {N_STEPS}) against one pack's {one_pack:.2f} Ah "
            f"instead of eq. 3.11 against both packs' {useful_capacity_ah():.2f} Ah",
        ),
        Disagreement(
            "steps_in_1h",
            THESIS["steps_in_1h"],
            b["steps_in_1h"],
            float(steps_in(one_pack, acc_no_steps, N_GROUPS * q_ah)),
            f"the 3.34-Ah accounting against one pack's {one_pack:.2f} Ah: each step charged "
            "twice per pack instead of once",
        ),
        Disagreement(
            "tau_g_max_nm",
            THESIS["tau_g_max_nm"],
            b["tau_g_max_nm"],
            None,
            "not explained by chapter 3's inputs (the text credits table 8.1's values, which "
            "do not enter eq. 3.9); table 3.4 uses the printed 25.42 N m",
        ),
    ]
    return out


def rel_diff(formula: float, thesis: float) -> float:
    """(formula − thesis) / thesis, dimensionless."""
    return (formula - thesis) / thesis
