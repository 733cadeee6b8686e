"""The batched engine's contract: per-env state, per-env resets, events."""

import numpy as np

from spacecrawl.sim.engine import BatchSim
from spacecrawl.sim.thrusters import net_thrust, split_thrust


def test_split_thrust_is_non_negative_clipped_and_signed():
    tmax = np.array([20.0, 20.0, 20.0, 20.0, 40.0, 20.0])
    six = split_thrust(np.array([[5.0, -7.0, 100.0], [-30.0, 0.0, -1.0]]), tmax)
    assert (six >= 0).all() and (six <= tmax).all()
    np.testing.assert_allclose(net_thrust(six), [[5.0, -7.0, 40.0], [-20.0, 0.0, -1.0]])


def test_environments_are_independent_and_reset_per_env(robot):
    sim = BatchSim(robot, n_envs=3, n_threads=2)
    q = sim.joint_pos
    thrust = np.array([[0, 0, 30.0], [0, 0, 0], [10.0, 0, 20.0]])
    for _ in range(20):
        sim.step(q, thrust)
    z = sim.base_pos[:, 2]
    assert z[0] > z[1] + 0.005 and z[2] > z[1] + 0.003
    assert np.allclose(sim.base_pos[1], sim.q_nominal[:3], atol=1e-6)  # env 1 had no command
    before = sim.qpos
    sim.reset(ids=[0])
    after = sim.qpos
    np.testing.assert_allclose(after[0], sim.q_nominal)
    np.testing.assert_array_equal(after[1:], before[1:])


def test_body_collision_and_link_contact_events(robot):
    sim = BatchSim(robot, n_envs=2, n_threads=1)
    # env 0: arms raised out of the way, body 0.25 m lower, thrusting down; env 1 stays in its stance
    qpos = np.tile(sim.q_nominal, (2, 1))
    joints = sim.arm_qadr.reshape(robot.n_arms, robot.n_joints)
    qpos[0, joints[:, 1]] = -1.3  # shoulder lift: upper arm up
    qpos[0, joints[:, 2:4]] = 0.0  # elbow and wrist straight
    qpos[0, 2] -= 0.25
    sim.reset(qpos=qpos)
    q = sim.joint_pos
    hit = np.zeros(2, bool)
    for _ in range(150):
        ev = sim.step(q, np.array([[0, 0, -20.0], [0, 0, 0]]))
        hit |= ev.body_collision
    assert hit[0] and not hit[1]
    assert sim.events.link_contacts[1] == 0


def test_no_nan_under_random_commands(robot):
    rng = np.random.default_rng(1)
    sim = BatchSim(robot, n_envs=4, n_threads=2)
    sim.reset(docked=np.ones((4, 4), bool))
    q0 = sim.joint_pos
    for _ in range(200):
        sim.step(q0 + rng.uniform(-0.5, 0.5, q0.shape), rng.uniform(-40, 40, (4, 3)), rng.random((4, 4)) > 0.3)
    assert np.isfinite(sim.qpos).all() and np.isfinite(sim.dock_force).all()


def test_plane_surface_is_the_plates_top_face(robot):
    """SimModel(plane=True): the flat plate collides as its top face's plane; a robot pushed onto it
    lands on its pads and a docked stance holds as on the box (the `cpu` training model's option).
    Unlike the 10 cm box, the plane is a half-space: nothing passes under it."""
    import mujoco

    from spacecrawl.sim.engine import SimModel

    box = BatchSim(robot, n_envs=2, n_threads=1, model=SimModel(contacts="surface", multiccd=False))
    flat = BatchSim(robot, n_envs=2, n_threads=1, model=SimModel(contacts="surface", multiccd=False, plane=True))
    g_box, g_flat = box.model.geom("surface"), flat.model.geom("surface")
    assert g_flat.type[0] == mujoco.mjtGeom.mjGEOM_PLANE and g_box.type[0] == mujoco.mjtGeom.mjGEOM_BOX
    assert g_flat.pos[2] == g_box.pos[2] + g_box.size[2]  # the top face
    for sim in (box, flat):
        sim.reset(docked=np.array([[False] * 4, [True] * 4]))
        q, pads = sim.joint_pos, np.zeros((2, 4), bool)
        for _ in range(100):  # env 0 thrusts down onto its pads, env 1 holds its docked stance
            ev = sim.step(q, np.array([[0, 0, -20.0], [0, 0, 0]]))
            pads |= sim.pad_contact
            assert not ev.body_collision.any()
        assert pads[0].all()
    np.testing.assert_allclose(flat.base_pos, box.base_pos, atol=1e-4)


def test_self_contacts_stop_a_folding_arm_as_the_evaluation_model_does(robot):
    """SimModel(contacts="self"): an elbow driven past the arm's base or into the body is stopped
    there, as in the evaluation model ("all"), and a folding-back elbow by its own upper arm;
    "surface" lets the links pass through (the jam that "surface" training never saw)."""
    from spacecrawl.sim.engine import SimModel

    reached = {}
    for contacts in ("surface", "self", "all"):
        sim = BatchSim(robot, n_envs=3, n_threads=1, model=SimModel(contacts=contacts))
        sim.reset(docked=np.ones((3, 4), bool))
        q = sim.joint_pos.copy()
        q[0, 2], q[1, 2], q[2, 1] = 3.0, -3.0, 2.5  # LF elbow forward, LF elbow back, LF shoulder lift
        for _ in range(100):
            sim.step(q, np.zeros((3, 3)))
        reached[contacts] = sim.joint_pos[[0, 1, 2], [2, 2, 1]]
        links = sim.events.link_contacts
        assert (links > 0).all() if contacts != "surface" else (links == 0).all()
    np.testing.assert_allclose(reached["surface"], [3.0, -3.0, 2.5], atol=0.02)
    np.testing.assert_allclose(reached["self"], reached["all"], atol=1e-3)
    assert (np.abs(reached["self"] - [3.0, -3.0, 2.5]) > 0.2).all()


def test_self_contacts_leave_one_arm_against_another_out(robot):
    """"self" drops exactly the pairs of two different arms' moving links: every other pair filter
    of the evaluation model is kept (the arm bases are fixed to the body, part of it)."""
    from spacecrawl.robot.model_builder import build_model

    full, self_ = build_model(robot, contacts="all"), build_model(robot, contacts="self")

    def collides(m, a, b):
        return bool((m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a]))

    body = full.body("body").id

    def arm(m, g):  # the arm of a moving link; None for the body, its fixed arm bases, the surface
        b = m.geom_bodyid[g]
        if m.body_weldid[b] == m.body_weldid[body]:
            return None
        name = m.body(b).name
        return next((a for a in robot.arm_names if name.startswith(f"{a}_")), None)

    def adjacent(m, a, b):  # never tested by MuJoCo: one rigid body, or a parent and its child
        ba, bb = m.body_weldid[m.geom_bodyid[a]], m.body_weldid[m.geom_bodyid[b]]
        return ba == bb or m.body_parentid[ba] == bb or m.body_parentid[bb] == ba

    dropped = kept = 0
    for a in range(full.ngeom):
        for b in range(a + 1, full.ngeom):
            if adjacent(full, a, b):
                continue
            if not collides(full, a, b):
                assert not collides(self_, a, b)
                continue
            other_arm = arm(full, a) is not None and arm(full, b) is not None and arm(full, a) != arm(full, b)
            assert collides(self_, a, b) != other_arm, (full.geom(a).name, full.geom(b).name)
            dropped, kept = dropped + other_arm, kept + (not other_arm)
    assert dropped > 0 and kept > 0
