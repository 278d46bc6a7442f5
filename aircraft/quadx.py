"""Helpers for this project's JSBSim quad-X multirotor "quadx".

The model (``aircraft/aircraft/quadx/quadx.xml``, motors and propellers in ``aircraft/engine/``,
flight-control system in ``aircraft/systems/quadx_fcs.xml``) is a 2.0 kg quad-X with four
``brushless_dc_motor`` engines (2212-class 980 Kv on 4S) and APC 10x4.7 SF propellers.  The
attitude, heading-rate and body-rate loops, the quad-X mixer and the thrust-to-throttle
linearisation run inside JSBSim at every step; an outer (position) controller only writes the
four inputs below, at its own rate.

Axes are JSBSim's body axes: x forward, y right, z down.  Angles are JSBSim's Euler angles
(``attitude/phi-rad``, ``attitude/theta-rad``, ``attitude/psi-rad``; 3-2-1 order).

Inputs (``PROPERTIES["inputs"]``)
    ``fcs/quadx/roll-cmd-rad``
        Roll angle command, rad; positive rolls right (right side down) and accelerates the
        vehicle to the right.  Limited to +-45 deg inside the FCS.
    ``fcs/quadx/pitch-cmd-rad``
        Pitch angle command, rad; positive is nose up.  A NEGATIVE pitch command tilts the thrust
        forward and accelerates the vehicle forward.  Limited to +-45 deg.
    ``fcs/quadx/yaw-rate-cmd-rps``
        Heading-rate command d(psi)/dt, rad/s; positive turns the nose right (clockwise seen from
        above).  Limited to +-3.5 rad/s.
    ``fcs/quadx/collective-cmd-norm``
        Total thrust command as a fraction (0..1) of the static sea-level maximum thrust
        (``MAX_THRUST_N``).  ``HOVER_COLLECTIVE`` holds hover; the thrust is linear in this
        command for a static propeller at sea level.
    ``fcs/quadx/engage``
        1 (the XML default, restored by ``reset_to_initial_conditions``): loops on.  0: loops
        off, every motor gets the collective, integrators reset.

Outputs (``PROPERTIES["outputs"]``)
    ``fcs/quadx/motor1-cmd-norm`` .. ``motor4-cmd-norm``
        Thrust command of each motor, 0..1 of its static maximum (PX4 numbering: 1 front right
        CCW, 2 rear left CCW, 3 front left CW, 4 rear right CW; engine index = number - 1).
    ``fcs/throttle-pos-norm[0]`` .. ``[3]``
        ESC throttle (fraction of the 14.8 V pack voltage) of each motor.
    ``fcs/quadx/saturated``
        1 while any motor command is clipped at 0 or 1.
    ``propulsion/engine[i]/propeller-rpm``, ``propulsion/engine[i]/thrust-lbs``,
    ``propulsion/engine[i]/current-amperes``
        Motor state from JSBSim's propulsion model.

Starting in the air: :func:`init_hover` sets ``ic/lat-geod-deg``, ``ic/long-gc-deg``,
``ic/terrain-elevation-ft``, ``ic/h-sl-ft`` and ``ic/psi-true-deg``, runs ``run_ic()``, then
:func:`spin_up` brings the propellers to hover speed while the airframe is held in place
(``forces/hold-down``).  The propellers start at 0 rpm after ``run_ic()`` and after
``reset_to_initial_conditions(0)`` (which also restores the FCS inputs to their XML defaults:
collective 0, engage 1); without a spin-up the vehicle starts falling and has a 2.4 m/s sink
rate by the time the propellers reach hover speed.
Thrust follows a command with a time constant of about 0.15 s.  The ground is a plane at
``position/terrain-elevation-asl-ft`` (writable, takes effect on the next step); the landing-gear
contacts are 0.131 m below the centre of gravity.
"""

from __future__ import annotations

import os

import aircraft

MODEL = "quadx"
FT = 0.3048
LBF = 4.4482216152605
SLUG_FT3 = 515.378818

#: Static thrust of one motor at full throttle, sea level (N), and of all four.
MAX_THRUST_PER_MOTOR_N = 10.41
MAX_THRUST_N = 4 * MAX_THRUST_PER_MOTOR_N
MASS_KG = 2.0

#: Collective that holds hover 10 m above sea level (ISA, air density ``HOVER_RHO`` kg/m^3),
#: found by closed loop (not trim: JSBSim's trim fails for rotorcraft) and re-measured by
#: ``tests/aircraft/test_quadx.py``.
HOVER_COLLECTIVE = 0.4712
HOVER_RHO = 1.2238
#: Measured: the hover collective grows as (HOVER_RHO / rho) ** 0.45 (0.492 at 1000 m, 0.539 at
#: 3000 m ISA; 0.448 to 0.458 between 1000 and 4000 m).
HOVER_DENSITY_EXPONENT = 0.45

PROPERTIES: dict[str, tuple[str, ...]] = {
    "inputs": (
        "fcs/quadx/roll-cmd-rad",
        "fcs/quadx/pitch-cmd-rad",
        "fcs/quadx/yaw-rate-cmd-rps",
        "fcs/quadx/collective-cmd-norm",
        "fcs/quadx/engage",
    ),
    "outputs": (
        "fcs/quadx/motor1-cmd-norm",
        "fcs/quadx/motor2-cmd-norm",
        "fcs/quadx/motor3-cmd-norm",
        "fcs/quadx/motor4-cmd-norm",
        "fcs/throttle-pos-norm[0]",
        "fcs/throttle-pos-norm[1]",
        "fcs/throttle-pos-norm[2]",
        "fcs/throttle-pos-norm[3]",
        "fcs/quadx/saturated",
    ),
}
ROLL_CMD, PITCH_CMD, YAW_RATE_CMD, COLLECTIVE_CMD, ENGAGE = PROPERTIES["inputs"]
MOTOR_CMDS = PROPERTIES["outputs"][:4]


def _quiet() -> None:
    """Silence JSBSim's console output for this thread (banner, load messages, warnings)."""
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    import jsbsim

    if hasattr(jsbsim, "FGLogger") and hasattr(jsbsim, "set_logger"):

        class _Silent(jsbsim.FGLogger):
            def set_level(self, level):
                pass

            def file_location(self, filename, line):
                pass

            def message(self, message):
                pass

            def format(self, format):
                pass

            def flush(self):
                pass

        logger = _Silent()
        jsbsim.set_logger(logger)
        _quiet.logger = logger  # keep a reference alive


def load(dt: float = 1 / 200):
    """A quiet ``jsbsim.FGFDMExec`` with the quadx loaded, time step ``dt`` seconds.

    Initial conditions are not run: set the ``ic/`` properties, then ``run_ic()``.
    """
    _quiet()
    import jsbsim

    fdm = jsbsim.FGFDMExec(str(aircraft.root_dir()))
    fdm.set_debug_level(0)
    if not fdm.load_model(MODEL):
        raise RuntimeError(f"JSBSim could not load {MODEL} from {aircraft.root_dir()}")
    fdm.set_dt(dt)
    return fdm


def hover_collective(rho: float | None = None) -> float:
    """The collective (fraction of ``MAX_THRUST_N``) that holds hover.

    ``rho`` is the air density in kg/m^3 (JSBSim: ``atmosphere/rho-slugs_ft3`` x 515.379);
    None means sea level.  The thrust-to-throttle map in the FCS is exact for sea-level air, so
    thinner air needs more collective.
    """
    if rho is None:
        return HOVER_COLLECTIVE
    return HOVER_COLLECTIVE * (HOVER_RHO / rho) ** HOVER_DENSITY_EXPONENT


def spin_up(fdm, collective: float | None = None, seconds: float = 1.0) -> None:
    """Run the propellers up to ``collective`` while the airframe is held in place.

    Call after ``run_ic()`` for an in-air start; ``collective`` defaults to
    :func:`hover_collective` at the current air density.  Sim time advances by ``seconds``
    (about 0.4 s reaches 90 % of hover rpm, 0.7 s 99 %); position, velocity and attitude stay
    those of the initial conditions.  The collective is left at ``collective``.
    """
    if collective is None:
        collective = hover_collective(fdm["atmosphere/rho-slugs_ft3"] * SLUG_FT3)
    fdm[COLLECTIVE_CMD] = collective
    fdm["forces/hold-down"] = 1
    for _ in range(max(1, round(seconds / fdm.get_delta_t()))):
        fdm.run()
    fdm["forces/hold-down"] = 0


def init_hover(fdm, lat_deg: float, lon_deg: float, h_sl_m: float, terrain_m: float = 0.0,
               psi_deg: float = 0.0, spin_seconds: float = 1.0) -> None:
    """Initial conditions for hovering at ``h_sl_m`` metres above sea level, then :func:`spin_up`.

    ``terrain_m`` is the ground height (a plane at that height, ``ic/terrain-elevation-ft``);
    ``psi_deg`` the heading, degrees clockwise from north.  Attitude level, velocity zero.
    """
    fdm["ic/lat-geod-deg"] = lat_deg
    fdm["ic/long-gc-deg"] = lon_deg
    fdm["ic/terrain-elevation-ft"] = terrain_m / FT
    fdm["ic/h-sl-ft"] = h_sl_m / FT
    fdm["ic/psi-true-deg"] = psi_deg
    fdm["ic/phi-deg"] = 0.0
    fdm["ic/theta-deg"] = 0.0
    for axis in ("u", "v", "w"):
        fdm[f"ic/{axis}-fps"] = 0.0
    for axis in ("p", "q", "r"):
        fdm[f"ic/{axis}-rad_sec"] = 0.0
    if not fdm.run_ic():
        raise RuntimeError("JSBSim rejected the initial conditions")
    spin_up(fdm, seconds=spin_seconds)
