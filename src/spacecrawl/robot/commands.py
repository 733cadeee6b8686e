"""`spacecrawl robot show`: print a robot description and optionally render a picture of it."""

from __future__ import annotations

import argparse
from pathlib import Path



def register(sub: argparse._SubParsersAction) -> None:
    robot = sub.add_parser("robot", help="inspect a robot description")
    rsub = robot.add_subparsers(dest="robot_command", metavar="ACTION")
    show = rsub.add_parser("show", help="print arms, joints, masses, limits; optionally render a PNG")
    show.add_argument("--config", default="reference", help="built-in robot name or a .toml path (default: reference)")
    show.add_argument("--png", type=Path, help="write a picture of the model at its nominal stance to this file")
    show.set_defaults(func=_show)
    robot.set_defaults(func=lambda a: robot.print_help() or 2)


def describe(desc) -> str:
    from spacecrawl.robot.centroidal import centroidal_model

    c = centroidal_model(desc)
    lines = [f"robot {desc.name}  ({desc.source})",
             f"  total mass {desc.total_mass:.3f} kg: body {desc.body_mass:.3f} kg + {desc.n_arms} arms x "
             f"{desc.arm_mass:.3f} kg",
             f"  body box half-size {list(desc.body_half_size)} m, starts {desc.initial_height} m above the surface",
             f"  inertia at the nominal stance (about the CoM, body frame) diag "
             f"[{c.inertia[0, 0]:.2f}, {c.inertia[1, 1]:.2f}, {c.inertia[2, 2]:.2f}] kg m^2",
             f"  arms ({desc.n_arms} x {desc.n_joints} joints):"]
    for m, ee in zip(desc.mounts, c.nominal_ee):
        lines.append(f"    {m.name:4s} mount {list(m.position)} yaw {m.yaw_deg:g} deg; nominal EE "
                     f"[{ee[0]:.3f}, {ee[1]:.3f}, {ee[2]:.3f}] m; box half-size {list(m.box_half_size)} m")
    lines.append("  links (per arm):")
    for link in desc.links:
        j = link.joint
        jt = (f"joint {j.name:13s} range [{j.range[0]:g}, {j.range[1]:g}] rad, torque limit {j.torque_limit:g} N m"
              if j else "fixed to the body")
        lines.append(f"    {link.name:10s} {link.mass:6.3f} kg  {link.length:.3f} m  {jt}")
    lines += [f"  PD: stiffness {desc.kp:g} N m/rad, damping {desc.kd:g} N m s/rad",
              f"  thrusters (+x,-x,+y,-y,+z,-z) max {list(desc.thrust_max)} N",
              f"  dock: capture within {desc.capture_distance} m, breaks above {desc.break_force:g} N",
              f"  simulation: {desc.integrator} at {desc.timestep * 1e3:g} ms, PD {desc.control_hz:g} Hz, "
              f"policy {desc.policy_hz:g} Hz; orbital perturbations {'on' if desc.orbit_enabled else 'off'}"]
    return "\n".join(lines)


def _show(args: argparse.Namespace) -> int:
    from spacecrawl.robot import load_robot

    desc = load_robot(args.config)
    print(describe(desc))
    if args.png:
        from spacecrawl.robot.render import render_nominal

        render_nominal(desc, args.png)
        print(f"wrote {args.png}")
    return 0
