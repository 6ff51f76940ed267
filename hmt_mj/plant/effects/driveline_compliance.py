"""Torsional compliance between the HMT output and the emulated vehicle (PHYSICS.md §5 item 8).

Physics
-------
The nominal model couples the HMT output rigidly to the vehicle inertia (equality
``gear_vehicle``). A real driveline (bench: torque flange, cardan shaft and dyno coupling;
tractor: bevel, final drive, axle shafts) is a torsional spring–damper. This effect replaces the
equality by the fixed tendon L = q_vehicle − q_hmt_out with

    T_shaft = −k·(L − L0) − c·dL/dt          (torque into the vehicle, N·m)

so that with the range locked the vehicle inertia J_veh swings on the shaft against the
drivetrain, which the speed-held input and the HSU's hydraulic spring k_HSU (referred to the
output) tie to the bench: a chain ground –k_HSU– J_hmt –k– J_veh. For k ≪ k_HSU its low mode is

    f ≈ sqrt(k_eff/J_veh) / 2π,   k_eff = k·k_HSU/(k + k_HSU) ≈ k,    ζ = c / (2·sqrt(k·J_veh)).

MuJoCo's ``implicitfast`` integrates the tendon damping implicitly; the spring is explicit and
stable for ω·dt ≪ 2 (ω = 2π·8 Hz, dt = 1e-4 s: ω·dt = 0.005).

Residual signature
------------------
Narrow-band, shift-locked ringing of the output torque (``tq_out_nm``) and of the output speed
after lock-up of the on-coming clutch (W in the paper's Fig. 14), at f above with damping ratio ζ;
the frequency shifts with the range (reflected inertia). No steady-state offset.

Parameters and sources
----------------------
``stiffness_nm_rad`` 1.0e4 N·m/rad: assumed (PHYSICS.md §5 item 8): the bench's output cardan
shaft, torque flange and dyno coupling referred to the HMT output. Below the HSU's hydraulic
spring referred to the output (≈ 4e4 N·m/rad: the rigid model rings at 15.1 Hz in range 2 with
J ≈ 4.5 kg·m²) the new mode is the vehicle inertia on the shaft, f ≈ sqrt(k/J_veh)/2π = 7.9 Hz
(7.4 Hz measured in tests/model/test_effects.py, the HSU spring in series lowers it).
``damping_ratio`` 0.05: assumed, the low end of PHYSICS.md §5 item 8's 0.05–0.2, so that the
ringing is clearly visible; the damping is c = 2ζ·sqrt(k·J_veh) (20 N·m·s/rad by default).

With :mod:`hmt_mj.plant.effects.gear_backlash` enabled too, the two share one coupling: the
shaft's spring in series with the mesh's flanks across the play (the stiffnesses in series,
the shaft's damper in series with the contact damping while the flanks touch, nothing in the
gap).

Cost per step (one plant period; ``benchmarks/bench_period.py``, the 20 s launch with this
effect alone, defaults, paper TCU; trimmed means on the shared 2-core machine): no Python at
all (the spring and its damper live in MuJoCo); ``mj_step`` changed by −0.12 µs per step at
dt=1e-3 s and +0.04 µs at 5e-4 s, within the noise. One ``mj_forward`` at attach.
"""

from __future__ import annotations

from typing import Any, ClassVar

from hmt_mj.params import DrivelineComplianceParams
from hmt_mj.plant.effects import Effect, register
from hmt_mj.plant.effects._coupling import SpringCoupling, add_tendon, both_enabled


@register
class DrivelineCompliance(Effect):
    """A torsional spring–damper instead of the rigid HMT output → vehicle coupling."""

    name: ClassVar[str] = "driveline_compliance"
    Params: ClassVar[type] = DrivelineComplianceParams
    outputs: ClassVar[tuple[str, ...]] = ("tq_out_nm", "w_out_rad_s")

    def build(self, spec: Any, params: Any) -> None:
        """Add the coupling tendon (k, c); the rigid equality is switched off at attach."""
        add_tendon(spec, params, self.name, self.p.stiffness_nm_rad, self.p.damping_nm_s_rad(
            params.vehicle.inertia_at_output_kgm2))

    def attach(self, plant: Any) -> None:
        """Pre-twist the spring to the initial torque and switch ``gear_vehicle`` off.

        With the gear backlash in the same coupling, the backlash pre-twists it (with its dead
        band) and this effect does nothing at run time.
        """
        if both_enabled(plant.params):
            return
        self.coupling = SpringCoupling(plant)
