"""The Study I pair built natively in MuJoCo, timed as a C rollout: the reference that
`uam-bench speed` sets the in-process loop against.

The same bodies as the paper preset: two quadrotors (1 kg, inertia 0.01/0.01/0.02 kg m^2)
each with a 2-joint arm (links 0.1 m, 0.1 kg) and a gripper, holding a 1 m, 0.8 kg beam
through two soft welds (the grasps); no contacts; 1 ms step, implicitfast, thrust and body
torques on each base and a motor on each joint, held at hover. Prints one line:
`mujoco <version> <steps> steps best <s> s: <x> sim-s/s`.
"""

import sys
import time

import mujoco
import numpy as np
from mujoco import rollout

G = 9.81


def arm(side: str, y: float) -> str:
    # Base, two hinged links hanging down, the gripper site at the second link's tip.
    return f"""
    <body name="{side}" pos="0 {y} 2">
      <freejoint/>
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.01 0.01 0.02"/>
      <site name="{side}_thrust"/>
      <body name="{side}_l1" pos="0 0 0">
        <joint name="{side}_q1" type="hinge" axis="1 0 0"/>
        <inertial pos="0 0 -0.05" mass="0.1" diaginertia="0.02 0.02 0.02"/>
        <body name="{side}_l2" pos="0 0 -0.1">
          <joint name="{side}_q2" type="hinge" axis="1 0 0"/>
          <inertial pos="0 0 -0.05" mass="0.1" diaginertia="0.02 0.02 0.02"/>
          <site name="{side}_grip" pos="0 0 -0.2"/>
        </body>
      </body>
    </body>"""


def actuators(side: str) -> str:
    return f"""
    <general site="{side}_thrust" gear="0 0 1 0 0 0"/>
    <general site="{side}_thrust" gear="0 0 0 1 0 0"/>
    <general site="{side}_thrust" gear="0 0 0 0 1 0"/>
    <general site="{side}_thrust" gear="0 0 0 0 0 1"/>
    <motor joint="{side}_q1"/>
    <motor joint="{side}_q2"/>"""


MJCF = f"""
<mujoco model="uam-pair">
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -{G}">
    <flag contact="disable"/>
  </option>
  <worldbody>
    {arm("leader", 0.5)}
    {arm("follower", -0.5)}
    <body name="beam" pos="0 0 1.7">
      <freejoint/>
      <inertial pos="0 0 0" mass="0.8" diaginertia="0.0667 0.00003 0.0667"/>
      <site name="beam_l" pos="0 0.5 0"/>
      <site name="beam_f" pos="0 -0.5 0"/>
    </body>
  </worldbody>
  <equality>
    <weld site1="leader_grip" site2="beam_l" solref="0.005 1"/>
    <weld site1="follower_grip" site2="beam_f" solref="0.005 1"/>
  </equality>
  <actuator>{actuators("leader")}{actuators("follower")}</actuator>
</mujoco>
"""


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 15.0
    repeat = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    model = mujoco.MjModel.from_xml_string(MJCF)
    data = mujoco.MjData(model)
    nstep = int(round(seconds / model.opt.timestep))
    hover = np.zeros(model.nu)
    # Each base carries itself, its arm and half the beam.
    hover[0] = hover[6] = (1.0 + 0.2 + 0.4) * G
    control = np.tile(hover, (1, nstep, 1))
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state0, spec)
    out = np.empty((1, nstep, state0.size))
    best = float("inf")
    for _ in range(repeat + 1):  # the first warms caches
        t0 = time.perf_counter()
        rollout.rollout(model, data, state0[None], control, state=out, skip_checks=False)
        best = min(best, time.perf_counter() - t0)
    if not np.all(np.isfinite(out[0, -1])):
        sys.exit("mujoco pair: the rollout diverged")
    print(f"mujoco {mujoco.__version__} {nstep} steps best {best:.4f} s: {seconds / best:.1f} sim-s/s")


if __name__ == "__main__":
    main()
