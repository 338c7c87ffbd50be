"""Air in a braided muscle behind real valves: the physics the controller's eq 4 stands in for.

The controller believes eq 4, a first-order pressure response with one time constant. The rig of
the paper's section IV is compressible air in a volume that moves:

- valve mass flow by ISO 6358: m = C p_up rho0 sqrt(T0 / T_up) phi(p_down / p_up), choked
  (phi = 1) at or below the critical pressure ratio b, subsonic above it
  (phi = sqrt(1 - ((r - b) / (1 - b))^2)); absolute pressures, C the sonic conductance;
- the muscle's volume from its braid, V(L) = L (b^2 - L^2) / (4 pi n^2) (whose -dV/dL is eq 1's
  phi(L)), minus the filler, plus the valve-to-muscle tube;
- a polytropic chamber with the gas mass as state: dm/dt = m_in - m_out and
  dp/dt = (k / V) (R T_supply m_in - (p V / m) m_out) - k p (dV/dt) / V, where k runs from 1
  (isothermal) to 1.4 (adiabatic); with the valves closed p V^k stays constant.

Everything here is a kernel of floats, so that the plant and the batch loop can call it compiled.
Pressures are absolute in this module; the sensors and the controller work in gauge pressure.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pam_joint_control.core.kernels import kernel, record, scalar_fields

GAS_CONSTANT_AIR_J_PER_KG_K = 287.0  # specific gas constant of dry air
ISO_REFERENCE_DENSITY_KG_PER_M3 = 1.185  # ISO 6358 reference air: 293.15 K, 100 kPa, 65 % RH
ISO_REFERENCE_TEMPERATURE_K = 293.15
STANDARD_ATMOSPHERE_PA = 101325.0
# Below this gas mass a vented muscle's temperature p V / (m R) is not defined: the outflow term
# uses the supply temperature instead (an empty muscle has nothing left to lose anyway).
MIN_GAS_MASS_KG = 1e-12


# Above this pressure ratio the valve's flow is a quadratic in the pressure difference that is
# linear at equal pressures (iso6358_mass_flow); ISO 6358's subsonic law would have an infinite
# slope at ratio 1, which with the supply pipe's small lumps a fixed RK4 step cannot follow
# (1e-5 off solve_ivp with the blend at 0.999 and a 0.1 ms step).
LINEAR_FLOW_RATIO = 0.99


@kernel
def iso6358_mass_flow(
    conductance_m3_per_s_pa: float,
    critical_ratio: float,
    upstream_pa: float,
    downstream_pa: float,
    upstream_temperature_k: float,
) -> float:
    """Return the mass flow [kg/s] through a valve from upstream to downstream (ISO 6358).

    Absolute pressures [Pa]; ``conductance_m3_per_s_pa`` is the sonic conductance C
    (1 dm^3/(s bar) = 1e-8 m^3/(s Pa)), ``critical_ratio`` the critical pressure ratio b. Zero
    when the downstream pressure is not below the upstream one (the caller orients the valve);
    above LINEAR_FLOW_RATIO a quadratic in the difference that meets the subsonic law with value
    and slope and is linear at equal pressures.
    """
    if upstream_pa <= downstream_pa or upstream_pa <= 0.0:
        return 0.0
    choked = (
        conductance_m3_per_s_pa
        * upstream_pa
        * ISO_REFERENCE_DENSITY_KG_PER_M3
        * math.sqrt(ISO_REFERENCE_TEMPERATURE_K / upstream_temperature_k)
    )
    ratio = downstream_pa / upstream_pa
    if ratio <= critical_ratio:
        return choked
    if ratio > LINEAR_FLOW_RATIO:
        # The last 1 % to equal pressures: a x + b x^2 in x = 1 - ratio, linear at equality as
        # a laminar flow is, and meeting the subsonic law with its value and its slope (no kink
        # for the integrator to stumble on), whose own slope is infinite at ratio 1.
        x = (LINEAR_FLOW_RATIO - critical_ratio) / (1.0 - critical_ratio)
        root = math.sqrt(1.0 - x * x)
        width = 1.0 - LINEAR_FLOW_RATIO
        slope = x / (root * (1.0 - critical_ratio))  # d phi / d(1 - ratio) where they meet
        linear = 2.0 * root / width - slope
        quadratic = (slope * width - root) / (width * width)
        gap = 1.0 - ratio
        return choked * (linear * gap + quadratic * gap * gap)
    x = (ratio - critical_ratio) / (1.0 - critical_ratio)
    return choked * math.sqrt(max(1.0 - x * x, 0.0))


@kernel
def braid_volume(length_m: float, braid_length_m: float, braid_turns: float) -> float:
    """Return the volume inside a braid of strand length b and n turns at length L [m^3].

    V(L) = L (b^2 - L^2) / (4 pi n^2); its derivative -dV/dL is eq 1's phi(L).
    """
    return (
        length_m
        * (braid_length_m * braid_length_m - length_m * length_m)
        / (4.0 * math.pi * braid_turns * braid_turns)
    )


@kernel
def braid_volume_rate(
    length_m: float, length_rate_m_per_s: float, braid_length_m: float, braid_turns: float
) -> float:
    """Return dV/dt of the braid [m^3/s] for a length changing at ``length_rate_m_per_s``."""
    slope = (braid_length_m * braid_length_m - 3.0 * length_m * length_m) / (
        4.0 * math.pi * braid_turns * braid_turns
    )
    return slope * length_rate_m_per_s


def cylinder_volume(length_m: float, diameter_m: float) -> float:
    """Return the volume of a cylinder (filler, tube) of a length and a diameter [m^3]."""
    return math.pi * 0.25 * diameter_m * diameter_m * length_m


class AirParameters(NamedTuple):
    """What the air path of one muscle is, in SI units.

    Each default's source: the paper's section IV (rig), ISO 6358 and textbook thermodynamics, or
    an assumption where neither gives a value (see docs/design.md 2.7).
    """

    atmosphere_pa: float = STANDARD_ATMOSPHERE_PA  # textbook standard atmosphere
    supply_temperature_k: float = 293.15  # assumption: room temperature
    # Assumption: 0.6 dm^3/(s bar) inlet and exhaust, the size of small fast solenoid valves; what
    # makes the rig's filling at 3 bar and 0.16 m first order with tau near 0.1 s (Fig. 5).
    inlet_conductance_m3_per_s_pa: float = 0.6e-8
    exhaust_conductance_m3_per_s_pa: float = 0.6e-8
    critical_ratio: float = 0.3  # assumption: ISO 6358's typical 0.2-0.5 for small valves
    polytropic_exponent: float = 1.2  # assumption: between isothermal 1.0 and adiabatic 1.4
    filler_length_m: float = 0.115  # the paper: the filler is 0.115 m long
    filler_diameter_m: float = 0.02  # and 0.02 m in diameter
    tube_length_m: float = 0.15  # the paper: 0.15 m from valve to muscle
    tube_diameter_m: float = 0.004  # assumption: 4 mm inner diameter (not given)
    supply_pipe_length_m: float = 1.5  # the paper: a 1.5 m PVC pipe from the source to the valves
    supply_pipe_diameter_m: float = 0.006  # of 6 mm inner diameter
    air_viscosity_pa_s: float = 1.81e-5  # textbook: dry air at 20 C


def dead_volume(air: AirParameters) -> float:
    """Return what the muscle's air volume has beyond the braid [m^3]: tube minus filler."""
    return cylinder_volume(air.tube_length_m, air.tube_diameter_m) - cylinder_volume(
        air.filler_length_m, air.filler_diameter_m
    )


@kernel
def air_rates(
    pressure_pa: float,
    gas_mass_kg: float,
    volume_m3: float,
    volume_rate_m3_per_s: float,
    inflow_kg_per_s: float,
    outflow_kg_per_s: float,
    polytropic_exponent: float,
    supply_temperature_k: float,
):
    """Return (dp/dt [Pa/s], dm/dt [kg/s]) of the air in a chamber (absolute pressure).

    Air comes in at the supply temperature and leaves at the chamber's, p V / (m R).
    """
    k = polytropic_exponent
    r_t_in = GAS_CONSTANT_AIR_J_PER_KG_K * supply_temperature_k
    r_t_out = pressure_pa * volume_m3 / gas_mass_kg if gas_mass_kg > MIN_GAS_MASS_KG else r_t_in
    pressure_rate = (k / volume_m3) * (
        r_t_in * inflow_kg_per_s - r_t_out * outflow_kg_per_s
    ) - k * pressure_pa * volume_rate_m3_per_s / volume_m3
    return pressure_rate, inflow_kg_per_s - outflow_kg_per_s


@kernel
def valve_flows(
    pressure_pa: float,
    inlet_open: bool,
    exhaust_open: bool,
    supply_pa: float,
    atmosphere_pa: float,
    inlet_conductance: float,
    exhaust_conductance: float,
    critical_ratio: float,
    supply_temperature_k: float,
    chamber_temperature_k: float,
):
    """Return (inflow, outflow, through the inlet) [kg/s] of a muscle at ``pressure_pa`` (abs).

    Through an open inlet from the supply (``supply_pa``: what the inlet valve sees upstream),
    through an open exhaust to the atmosphere; a flow that runs backwards (a muscle above the
    supply, or below the atmosphere) is counted as the opposite one. The third value is the
    inlet's net flow into the muscle, what the supply side loses.
    """
    inflow, outflow, through_inlet = 0.0, 0.0, 0.0
    if inlet_open:
        forward = iso6358_mass_flow(
            inlet_conductance, critical_ratio, supply_pa, pressure_pa, supply_temperature_k
        )
        backward = iso6358_mass_flow(
            inlet_conductance, critical_ratio, pressure_pa, supply_pa, chamber_temperature_k
        )
        inflow += forward
        outflow += backward
        through_inlet = forward - backward
    if exhaust_open:
        outflow += iso6358_mass_flow(
            exhaust_conductance, critical_ratio, pressure_pa, atmosphere_pa, chamber_temperature_k
        )
        inflow += iso6358_mass_flow(
            exhaust_conductance, critical_ratio, atmosphere_pa, pressure_pa, supply_temperature_k
        )
    return inflow, outflow, through_inlet


@kernel
def chamber_rates(
    pressure_pa: float,
    gas_mass_kg: float,
    length_m: float,
    length_rate_m_per_s: float,
    inlet_open: bool,
    exhaust_open: bool,
    upstream_pa: float,
    constants,
):
    """Return (dp/dt, dm/dt, inlet flow) of one muscle's air, its inlet fed at ``upstream_pa``.

    ``constants``: a one-element record (air_constants, or the plant's) with AirParameters'
    fields and ``braid_length_m``, ``braid_turns``, ``dead_volume_m3``. Absolute pressures; the
    inlet flow [kg/s] is what the supply side loses to this muscle (valve_flows).
    """
    c = constants[0]
    volume = braid_volume(length_m, c.braid_length_m, c.braid_turns) + c.dead_volume_m3
    volume_rate = braid_volume_rate(length_m, length_rate_m_per_s, c.braid_length_m, c.braid_turns)
    chamber_temperature = (
        pressure_pa * volume / (gas_mass_kg * GAS_CONSTANT_AIR_J_PER_KG_K)
        if gas_mass_kg > MIN_GAS_MASS_KG
        else c.supply_temperature_k
    )
    inflow, outflow, through_inlet = valve_flows(
        pressure_pa,
        inlet_open,
        exhaust_open,
        upstream_pa,
        c.atmosphere_pa,
        c.inlet_conductance_m3_per_s_pa,
        c.exhaust_conductance_m3_per_s_pa,
        c.critical_ratio,
        c.supply_temperature_k,
        chamber_temperature,
    )
    pressure_rate, mass_rate = air_rates(
        pressure_pa,
        gas_mass_kg,
        volume,
        volume_rate,
        inflow,
        outflow,
        c.polytropic_exponent,
        c.supply_temperature_k,
    )
    return pressure_rate, mass_rate, through_inlet


@kernel
def chamber_derivatives(
    pressure_pa: float,
    gas_mass_kg: float,
    length_m: float,
    length_rate_m_per_s: float,
    inlet_open: bool,
    exhaust_open: bool,
    constants,
):
    """Return (dp/dt, dm/dt) of one muscle's air fed straight from the supply (``supply_abs_pa``).

    chamber_rates without a supply pipe.
    """
    pressure_rate, mass_rate, _ = chamber_rates(
        pressure_pa,
        gas_mass_kg,
        length_m,
        length_rate_m_per_s,
        inlet_open,
        exhaust_open,
        constants[0].supply_abs_pa,
        constants,
    )
    return pressure_rate, mass_rate


@kernel
def advance_chamber(
    pressure_pa: float,
    gas_mass_kg: float,
    start_length_m: float,
    end_length_m: float,
    duration_s: float,
    inlet_open: bool,
    exhaust_open: bool,
    constants,
    substeps: int,
):
    """Integrate one muscle's (pressure, gas mass) over one valve segment; return both at its end.

    Classic RK4 in ``substeps`` equal steps, the valves fixed, the length moving linearly from
    ``start_length_m`` to ``end_length_m`` over ``duration_s`` [s].
    """
    if duration_s <= 0.0:
        return pressure_pa, gas_mass_kg
    h = duration_s / substeps
    rate = (end_length_m - start_length_m) / duration_s
    p, m = pressure_pa, gas_mass_kg
    for i in range(substeps):
        length = start_length_m + rate * i * h
        k1p, k1m = chamber_derivatives(p, m, length, rate, inlet_open, exhaust_open, constants)
        mid = length + 0.5 * h * rate
        k2p, k2m = chamber_derivatives(
            p + 0.5 * h * k1p, m + 0.5 * h * k1m, mid, rate, inlet_open, exhaust_open, constants
        )
        k3p, k3m = chamber_derivatives(
            p + 0.5 * h * k2p, m + 0.5 * h * k2m, mid, rate, inlet_open, exhaust_open, constants
        )
        k4p, k4m = chamber_derivatives(
            p + h * k3p, m + h * k3m, length + h * rate, rate, inlet_open, exhaust_open, constants
        )
        p += h / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p)
        m += h / 6.0 * (k1m + 2.0 * k2m + 2.0 * k3m + k4m)
    return p, m


# Ratio of specific heats of air: the speed of sound is sqrt(gamma R T) whatever the polytropic
# exponent of the muscle's slow exchanges (a pressure wave is adiabatic).
HEAT_CAPACITY_RATIO_AIR = 1.4


def tube_transport_delay_s(air: AirParameters) -> float:
    """Return how long a pressure wave takes down the valve-to-muscle tube [s]: L / c.

    c = sqrt(gamma R T) at the supply temperature (343 m/s at 293 K); a valve's opening or closing
    reaches the muscle that much later, which the physical plant adds to both valve delays.
    """
    speed_of_sound = math.sqrt(
        HEAT_CAPACITY_RATIO_AIR * GAS_CONSTANT_AIR_J_PER_KG_K * air.supply_temperature_k
    )
    return air.tube_length_m / speed_of_sound


# The supply pipe in lumps: each a volume and the inertia and wall friction of the air between two,
# 0.5 m of the paper's pipe, a wave's 1.5 ms. Three resolve the pipe's 4.4 ms transit and keep
# its waves well inside the RK4 step (c h / length 0.09 at 0.125 ms); finer lumps are smaller
# volumes, which an open valve couples to the muscle ever more stiffly.
SUPPLY_PIPE_SEGMENTS = 3
# Below this Reynolds number the wall friction is laminar (64 / Re), above it Blasius's
# 0.316 Re^-1/4: where the two meet, so that the friction has no jump.
LAMINAR_LIMIT_REYNOLDS = 1187.0


@kernel
def pipe_friction_drop(
    flow_kg_per_s: float,
    density_kg_per_m3: float,
    length_m: float,
    diameter_m: float,
    viscosity_pa_s: float,
) -> float:
    """Return the wall friction's pressure drop [Pa] over a length of pipe, signed as the flow.

    Darcy-Weisbach, f (L / d) rho v |v| / 2, with f = 64 / Re (laminar, so 32 mu L v / d^2) up to
    LAMINAR_LIMIT_REYNOLDS and Blasius's 0.316 Re^-1/4 above.
    """
    area = 0.25 * math.pi * diameter_m * diameter_m
    speed = flow_kg_per_s / (density_kg_per_m3 * area)
    reynolds = abs(flow_kg_per_s) * diameter_m / (area * viscosity_pa_s)
    if reynolds <= LAMINAR_LIMIT_REYNOLDS:
        return 32.0 * viscosity_pa_s * length_m * speed / (diameter_m * diameter_m)
    friction_factor = 0.316 / math.sqrt(math.sqrt(reynolds))  # Re^-1/4, cheaper than pow
    return friction_factor * (length_m / diameter_m) * density_kg_per_m3 * speed * abs(speed) / 2.0


@kernel
def supply_pipe_rates(x, first: int, draw_kg_per_s: float, constants, rates) -> None:
    """Write the supply pipe's rates into ``rates[first:first + 2 SUPPLY_PIPE_SEGMENTS]``.

    ``x[first + j]``: the absolute pressure of lump j (0 at the source, the last at the valves)
    [Pa]; ``x[first + N + j]``: the mass flow into lump j from the one before (the source, at
    ``supply_abs_pa``, for j = 0) [kg/s]; ``draw_kg_per_s``: what the inlet valves take from the
    last lump. Each lump's air is compressed adiabatically at the supply temperature (its waves
    travel at the speed of sound): dp/dt = gamma R T (in - out) / V; each flow is pushed by the
    pressure difference and held back by the wall: dq/dt = (A / l) (p_before - p - friction).
    """
    c = constants[0]
    n = SUPPLY_PIPE_SEGMENTS
    length = c.supply_pipe_length_m / n
    area = 0.25 * math.pi * c.supply_pipe_diameter_m * c.supply_pipe_diameter_m
    r_t = GAS_CONSTANT_AIR_J_PER_KG_K * c.supply_temperature_k
    stiffness = HEAT_CAPACITY_RATIO_AIR * r_t / (area * length)
    for j in range(n):
        before = c.supply_abs_pa if j == 0 else x[first + j - 1]
        pressure, flow = x[first + j], x[first + n + j]
        density = 0.5 * (before + pressure) / r_t
        friction = pipe_friction_drop(
            flow, density, length, c.supply_pipe_diameter_m, c.air_viscosity_pa_s
        )
        rates[first + n + j] = area / length * (before - pressure - friction)
        onward = x[first + n + j + 1] if j + 1 < n else draw_kg_per_s
        rates[first + j] = stiffness * (flow - onward)


def gas_mass(pressure_pa: float, volume_m3: float, temperature_k: float) -> float:
    """Return the air mass [kg] at an absolute pressure, volume and temperature (ideal gas)."""
    return pressure_pa * volume_m3 / (GAS_CONSTANT_AIR_J_PER_KG_K * temperature_k)


# ISO 8778's standard reference atmosphere (ANR), in which pneumatic flows and air consumption are
# stated: 20 degC (293.15 K), 100 kPa absolute. Of dry air (R = 287.05 J/(kg K)):
# rho_N = 100e3 / (287.05 * 293.15) = 1.18837 kg/m^3.
NORMAL_PRESSURE_PA = 100e3
NORMAL_TEMPERATURE_K = 293.15
NORMAL_GAS_CONSTANT_J_PER_KG_K = 287.05
NORMAL_DENSITY_KG_PER_M3 = NORMAL_PRESSURE_PA / (
    NORMAL_GAS_CONSTANT_J_PER_KG_K * NORMAL_TEMPERATURE_K
)


def normal_litres(mass_kg: float) -> float:
    """Return the volume [NL] a mass of air [kg] takes at ISO 8778's standard reference atmosphere.

    That is 20 degC and 100 kPa absolute; of dry air, rho_N = 100e3 / (287.05 * 293.15)
    = 1.18837 kg/m^3, so 1 NL is 1.18837e-3 kg (1 g is 0.8415 NL). ISO 8778 also states a
    relative humidity of 65 %, with which its density is ISO 6358's 1.185 kg/m^3
    (ISO_REFERENCE_DENSITY_KG_PER_M3), 0.3 % lower; the plant's supply is dry air.

    "NL/min", normal litres per minute, is therefore a mass flow written as a volume flow: the
    litres per minute the air would fill at the reference atmosphere, whatever pressure it flows
    at (1 NL/min = 1.98062e-5 kg/s). Other references give other "normal" litres: DIN 1343's
    0 degC and 101.325 kPa (1.2923 kg/m^3 dry) makes the same mass 8 % fewer of them, so a
    datasheet's figure needs its reference.
    """
    return mass_kg / NORMAL_DENSITY_KG_PER_M3 * 1e3


def air_constant_fields(air: AirParameters, supply_gauge_pa: float) -> dict:
    """Return the fields chamber_rates and supply_pipe_rates read besides the braid's.

    ``air``'s fields, the absolute supply pressure and the dead volume.
    """
    return {
        **scalar_fields(air),
        "supply_abs_pa": float(supply_gauge_pa + air.atmosphere_pa),
        "dead_volume_m3": float(dead_volume(air)),
    }


def air_constants(
    air: AirParameters, braid_length_m: float, braid_turns: float, supply_gauge_pa: float = 400e3
):
    """Return a record chamber_rates reads, for one braid (the plant's holds the same)."""
    return record(
        air_constant_fields(air, supply_gauge_pa),
        {"braid_length_m": float(braid_length_m), "braid_turns": float(braid_turns)},
    )
