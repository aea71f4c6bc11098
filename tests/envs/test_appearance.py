"""Appearance variants (visual only), the objects' printed labels and extra RGB cameras of
gym_pour, on real MuJoCo renders."""

import re

import cv2
import gymnasium as gym
import mujoco
import numpy as np
import pytest

import gym_pour  # noqa: F401  (before mujoco renders: MUJOCO_GL=egl)
from gym_pour import PourEnvError, drivers, labels, scene
from gym_pour.perception import Camera, project
from gym_pour.transforms import transform_points

PRINTED = ("default", "table_dark", "table_texture", "background", "lighting")
# what the printed objects add to the XML: per label a texture, a material, a mesh and a geom
LABEL_PARTS = re.compile(r'(\n *)?<(texture|material|mesh|geom) name="(cup|bottle)_label"[^>]*/>')


@pytest.fixture(scope="module")
def renders():
    """Front image (60 x 80) and labels after the same seeded reset, per appearance."""
    env = gym.make("gym_pour/PourHuman-v0", image_size=(60, 80), n_grains=10, render_size=(60, 80))
    out = {}
    for name in scene.APPEARANCES:
        obs, info = env.reset(seed=3, options={"appearance": name, "configuration": "A1->C1"})
        labels_img = env.unwrapped.render_views()[2]
        out[name] = (obs["pixels"], info["T_world_bottle"], env.unwrapped.grain_positions(), labels_img)
    env.close()
    return out


def _xml(appearance, robot=None, cup="original", bottle="original", movable=False):
    parts = drivers.make_driver(robot, 10.0, 50).scene_parts(scene.bottle_spec(bottle))
    return scene.scene_xml(scene.cup_spec(cup), n_grains=3, camera_xml=Camera().mjcf(), appearance=appearance,
                           bottle=scene.bottle_spec(bottle), cup_slide_armature_kg=0.5 if movable else None, **parts)


def _model(appearance, robot=None, cup="original", bottle="original", movable=False):
    assets = scene.scene_assets(scene.cup_spec(cup), scene.bottle_spec(bottle), appearance)
    return mujoco.MjModel.from_xml_string(_xml(appearance, robot, cup, bottle, movable), assets)


def test_plain_is_the_original_scene_and_default_adds_only_the_labels():
    xml = scene.scene_xml(scene.cup_spec("original"), "", 1, Camera().mjcf())
    assert xml == scene.scene_xml(scene.cup_spec("original"), "", 1, Camera().mjcf(), appearance="default")
    assert "backdrop" not in xml and "table_tex" not in xml and 'rgba="0.62 0.48 0.34 1"' in xml
    for robot, cup, bottle, movable in ((None, "original", "original", False), (None, "green", "tall", True),
                                        ("franka", "white", "original", False), ("kinova", "yellow", "tall", False)):
        plain, default = _xml("plain", robot, cup, bottle, movable), _xml("default", robot, cup, bottle, movable)
        assert "_label" not in plain and "mesh" not in plain
        assert LABEL_PARTS.sub("", default) == plain
        parts = [m.group(0) for m in LABEL_PARTS.finditer(default)]
        assert len(parts) == 8  # 2 x (texture, material, mesh, geom)
        for name in PRINTED:  # the same labels on every printed variant
            assert [m.group(0) for m in LABEL_PARTS.finditer(_xml(name, robot, cup, bottle, movable))] == parts
    assert scene.scene_assets(scene.cup_spec("original"), scene.bottle_spec("original"), "plain") == {}


def test_labels_leave_the_physics_unchanged():
    """Massless, contact-free label geoms: every body's mass, centre of mass and inertia are
    bit for bit those of the plain scene (the bottle in the human's free body and in the arm's hand)."""
    for robot, cup, bottle, movable in ((None, "original", "original", False), (None, "green", "tall", True),
                                        ("franka", "white", "tall", False)):
        m_plain, m_print = _model("plain", robot, cup, bottle, movable), _model("default", robot, cup, bottle, movable)
        assert m_print.ngeom == m_plain.ngeom + 2 and (m_print.nbody, m_print.nv) == (m_plain.nbody, m_plain.nv)
        for field in ("body_mass", "body_subtreemass", "body_inertia", "body_ipos", "body_iquat", "dof_armature"):
            np.testing.assert_array_equal(getattr(m_print, field), getattr(m_plain, field), err_msg=f"{field} {robot}")
        for name in ("cup", "bottle"):
            g = m_print.geom(f"{name}_label")
            assert m_print.body(g.bodyid[0]).name == name
            assert (g.contype[0], g.conaffinity[0], g.group[0]) == (0, 0, 1)
        d0, d1 = mujoco.MjData(m_plain), mujoco.MjData(m_print)
        for _ in range(200):
            mujoco.mj_step(m_plain, d0)
            mujoco.mj_step(m_print, d1)
        np.testing.assert_array_equal(d1.qpos, d0.qpos)


def _box_edge_points(m, body: int) -> np.ndarray:
    """Points (N, 3) on the edges of the body's box geoms, in the body frame (m)."""
    s = np.linspace(-1, 1, 11)
    pts = []
    for g in np.flatnonzero((m.geom_bodyid == body) & (m.geom_type == mujoco.mjtGeom.mjGEOM_BOX)):
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, m.geom_quat[g])
        h = m.geom_size[g]
        for ax in range(3):
            o1, o2 = [i for i in range(3) if i != ax]
            for a in (-1, 1):
                for b in (-1, 1):
                    e = np.zeros((s.size, 3))
                    e[:, ax], e[:, o1], e[:, o2] = s * h[ax], a * h[o1], b * h[o2]
                    pts.append(e @ R.reshape(3, 3).T + m.geom_pos[g])
    return np.concatenate(pts)


@pytest.mark.parametrize("cup", sorted(scene.CUP_VARIANTS))
def test_label_tubes_clear_the_walls_and_leave_the_cup_open(cup):
    bottle = "tall" if cup == "green" else "original"
    m = _model("default", None, cup, bottle)
    cup_spec, bottle_spec = scene.cup_spec(cup), scene.bottle_spec(bottle)
    for name, tube in (("cup", labels.cup_label_tube(cup_spec)),
                       ("bottle", labels.bottle_label_tube(bottle_spec, scene.BOTTLE_BODY_BOXES))):
        body = m.body(name).id
        pts = _box_edge_points(m, body)
        band = pts[(pts[:, 2] >= tube.z0_m) & (pts[:, 2] <= tube.z1_m)]
        s = (band[:, 2] - tube.z0_m) / (tube.z1_m - tube.z0_m)
        r_label = tube.r0_m + s * (tube.r1_m - tube.r0_m)  # the facets' flats
        assert band.size and (np.hypot(band[:, 0], band[:, 1]) < r_label).all(), name
        # the compiled mesh is that tube: 0.8 mm thick, from z0 to z1, in the object's frame
        g = m.geom(f"{name}_label")
        mesh = m.mesh(int(g.dataid[0]))
        v = m.mesh_vert[mesh.vertadr[0]:mesh.vertadr[0] + mesh.vertnum[0]]
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, g.quat)
        v = v @ R.reshape(3, 3).T + g.pos
        r, k = np.hypot(v[:, 0], v[:, 1]), 1 / np.cos(np.pi / labels.N_SEGMENTS)
        np.testing.assert_allclose([v[:, 2].min(), v[:, 2].max()], [tube.z0_m, tube.z1_m], atol=1e-6)
        np.testing.assert_allclose([r.min(), r.max()], [k * min(tube.r0_m, tube.r1_m),
                                                        k * (max(tube.r0_m, tube.r1_m) + 0.0008)], atol=1e-6)
        assert m.mesh_texcoordnum[mesh.id] == mesh.vertnum[0] == 8 * (labels.N_SEGMENTS + 1)  # none merged
    cup_tube = labels.cup_label_tube(cup_spec)
    assert cup_tube.z1_m < cup_spec.height_m - 0.005  # below the rim: the opening stays open
    if cup_spec.inner_radius_bottom_m != cup_spec.inner_radius_rim_m:
        assert cup_tube.r1_m - cup_tube.r0_m > 0.8 * (cup_spec.inner_radius_rim_m - cup_spec.inner_radius_bottom_m)


def test_prints_are_deterministic_and_differ_per_variant():
    seen = set()
    for cup in scene.CUP_VARIANTS:
        for bottle in scene.BOTTLE_VARIANTS:
            a = scene.scene_assets(scene.cup_spec(cup), scene.bottle_spec(bottle))
            labels.print_texture.cache_clear()
            assert a == scene.scene_assets(scene.cup_spec(cup), scene.bottle_spec(bottle))
            assert set(a) == {"cup_label.png", "bottle_label.png"} and all(v.startswith(b"\x89PNG") for v in a.values())
            seen.update(a.values())
    assert len(seen) == len(scene.CUP_VARIANTS) + len(scene.BOTTLE_VARIANTS)
    for spec in (*scene.CUP_VARIANTS.values(), *scene.BOTTLE_VARIANTS.values()):
        assert len(labels.print_colours(spec.rgba)) >= 2, spec.name
    # MuJoCo decodes the PNG to exactly the generated pixels; the object's colour stays the background
    spec = scene.cup_spec("green")
    tube = labels.cup_label_tube(spec)
    img = labels.print_texture(spec.rgba, "cup:green", tube.circumference_m, tube.z1_m - tube.z0_m)
    m = _model("default", None, "green", "original")
    t = m.texture("cup_label")
    tex = m.tex_data[t.adr[0]:t.adr[0] + t.height[0] * t.width[0] * 3].reshape(t.height[0], t.width[0], 3)
    np.testing.assert_array_equal(tex, img)
    base = np.all(img == np.round(np.array(spec.rgba[:3]) * 255).astype(np.uint8), axis=-1).mean()
    assert 0.25 < base < 0.6


@pytest.fixture(scope="module")
def front_320():
    """render_views at 240 x 320 of the same scene, printed (default) and plain; plus the env's camera."""
    env = gym.make("gym_pour/PourHuman-v0", image_size=(240, 320), obs_every=0, n_grains=10)
    out = {}
    for name in ("default", "plain"):
        env.reset(seed=1, options={"configuration": "A1->C1", "appearance": name})
        out[name] = env.unwrapped.render_views()
    out["env"] = env.unwrapped
    yield out
    env.close()


def test_printed_objects_have_trackable_texture(front_320):
    """Inside the objects' masks (one pixel in from the outline) the print gives a high grey-level
    std and many strong corners (min eigenvalue of the structure tensor); the plain objects nearly none."""
    stats = {}
    for name in ("default", "plain"):
        rgb, _, lab = front_320[name]
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        strength = cv2.cornerMinEigenVal(grey.astype(np.float32), 3)
        corners = cv2.goodFeaturesToTrack(grey, 1000, 0.05, 3)[:, 0].round().astype(int)
        for obj in ("bottle", "cup"):
            inner = cv2.erode((lab == scene.LABELS[obj]).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
            assert inner.sum() > 300, (name, obj)
            stats[name, obj] = (grey[inner].std(), int((strength[inner] > 1000).sum()),
                                int(inner[corners[:, 1], corners[:, 0]].sum()))
    for obj in ("bottle", "cup"):
        (std_p, strong_p, gftt_p), (std_0, strong_0, gftt_0) = stats["default", obj], stats["plain", obj]
        assert std_p > 30 and strong_p >= 50 and gftt_p >= 12, (obj, stats)
        assert std_0 < 25 and strong_0 <= 10 and gftt_0 <= gftt_p / 2, (obj, stats)


def test_label_pixels_are_segmented_as_their_object(front_320):
    env = front_320["env"]
    rgb, depth, lab = front_320["default"]
    rgb_plain, _, lab_plain = front_320["plain"]
    # (a) every pixel the print changed belongs to the bottle or the cup
    changed = np.abs(rgb.astype(int) - rgb_plain).max(-1) > 30
    assert changed.sum() > 500
    assert np.isin(lab[changed], [scene.LABELS["bottle"], scene.LABELS["cup"]]).mean() > 0.99
    # (b) the visible points of each label band project into its object's mask
    cam = env._sim.cameras.main
    poses = {"bottle": env._sim.T_world_bottle(), "cup": env.T_world_cup}
    tubes = {"bottle": labels.bottle_label_tube(env.bottle_spec, scene.BOTTLE_BODY_BOXES),
             "cup": labels.cup_label_tube(env.cup_spec)}
    for obj, tube in tubes.items():
        th, z = np.meshgrid(np.linspace(0, 2 * np.pi, 90, endpoint=False), np.linspace(tube.z0_m, tube.z1_m, 12)[1:-1])
        r = tube.r0_m + (z - tube.z0_m) / (tube.z1_m - tube.z0_m) * (tube.r1_m - tube.r0_m) + tube.thickness_m
        local = np.stack([r * np.cos(th), r * np.sin(th), z], -1).reshape(-1, 3)
        world = transform_points(poses[obj], local)
        normal = (local * [1, 1, 0]) @ poses[obj][:3, :3].T  # radial, outward
        to_cam = cam.T_world_cam[:3, 3] - world
        facing = np.einsum("ij,ij->i", normal, to_cam) > 0.3 * np.linalg.norm(normal, axis=1) * np.linalg.norm(to_cam, axis=1)
        uv, zc = project(world, cam.K, cam.T_world_cam)
        px = np.round(uv).astype(int)
        inside = (px[:, 0] >= 0) & (px[:, 0] < 320) & (px[:, 1] >= 0) & (px[:, 1] < 240)
        sel = facing & inside
        seen = sel.copy()
        seen[sel] = np.abs(depth[px[sel, 1], px[sel, 0]] - zc[sel]) < 0.004  # not hidden (the hand)
        assert seen.sum() > 100, obj
        assert (lab[px[seen, 1], px[seen, 0]] == scene.LABELS[obj]).mean() > 0.98, obj
        # the mask under the print covers at least the plain object's
        plain = lab_plain == scene.LABELS[obj]
        assert (lab[plain] == scene.LABELS[obj]).mean() > 0.98, obj


def test_robot_hand_carries_the_printed_bottle():
    env = gym.make("gym_pour/PourFranka-v0", image_size=(48, 64), n_grains=5, start_lift_m=0.09)
    env.reset(seed=0, options={"configuration": "A1->B1"})
    base = env.unwrapped
    g = base.model.geom("bottle_label").id
    assert base.model.body(base.model.body_parentid[base.model.geom_bodyid[g]]).name == "hand"
    assert base._geom_label[g] == scene.LABELS["bottle"]
    assert base._geom_label[base.model.geom("cup_label").id] == scene.LABELS["cup"]
    env.close()


def test_every_variant_renders_and_differs_from_default(renders):
    assert set(renders) == {"default", "plain", "table_dark", "table_texture", "background", "lighting"}
    ref = renders["default"][0].astype(float)
    for name, (img, _, _, _) in renders.items():
        assert img.shape == (60, 80, 3) and img.dtype == np.uint8
        diff = np.abs(img.astype(float) - ref).mean()
        if name == "default":
            assert diff == 0.0
        elif name == "plain":  # only the objects differ
            changed = np.abs(img.astype(float) - ref).max(-1) > 0
            assert changed.sum() > 20
            assert np.isin(renders["default"][3][changed], [scene.LABELS["bottle"], scene.LABELS["cup"]]).mean() > 0.95
        else:
            assert diff > 2.0, f"{name}: mean pixel difference {diff:.2f} from default"


def test_variants_change_what_they_say(renders):
    ref = renders["default"][0].astype(float)
    table = np.s_[45:, 20:60]  # lower middle of the front view: table top
    assert renders["table_dark"][0][table].mean() < 0.6 * ref[table].mean()

    def lum(img):
        return img[table].astype(float).mean(-1)

    assert lum(renders["table_texture"][0]).std() > 2 * lum(ref).std()  # checker pattern
    assert renders["lighting"][0].astype(float).mean() < ref.mean()  # dimmer headlight
    top = np.s_[:6]  # behind the robot: the backdrop
    assert np.abs(renders["background"][0][top].astype(float) - ref[top]).mean() > 10


def test_appearance_is_visual_only(renders):
    _, T_ref, g_ref, _ = renders["default"]
    for name, (_, T, g, _) in renders.items():
        np.testing.assert_allclose(T, T_ref, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(g, g_ref, atol=1e-9, err_msg=name)


def test_unknown_appearance_raises():
    with pytest.raises(PourEnvError, match="unknown appearance 'neon'.*table_dark"):
        gym.make("gym_pour/PourHuman-v0", appearance="neon")
    env = gym.make("gym_pour/PourHuman-v0", n_grains=5, image_size=(30, 40))
    with pytest.raises(PourEnvError, match="unknown appearance"):
        env.reset(seed=0, options={"appearance": "neon"})
    with pytest.raises(PourEnvError, match="unknown appearance"):
        scene.scene_xml(scene.cup_spec("original"), "", 1, Camera().mjcf(), appearance="neon")
    with pytest.raises(PourEnvError, match="objects must be 'printed' or 'plain'"):
        scene.Appearance("odd", objects="glossy")


def test_side_camera_render_rgb():
    env = gym.make("gym_pour/PourFranka-v0", image_size=(32, 32), n_grains=5, extra_cameras=("side",),
                   start_lift_m=0.09)
    base = env.unwrapped
    with pytest.raises(PourEnvError, match="reset"):
        base.render_rgb("side")
    obs, _ = env.reset(seed=0, options={"configuration": "A1->B1"})
    side = base.render_rgb("side", (32, 32))
    assert side.shape == (32, 32, 3) and side.dtype == np.uint8 and side.std() > 5
    assert base.render_rgb("side").shape == (96, 96, 3)  # the camera's own size
    np.testing.assert_array_equal(base.render_rgb("front", (32, 32)), obs["pixels"])
    assert np.abs(side.astype(float) - obs["pixels"]).mean() > 10
    with pytest.raises(PourEnvError, match="unknown camera 'wrist'"):
        base.render_rgb("wrist")
    with pytest.raises(PourEnvError, match="offscreen"):
        base.render_rgb("side", (2000, 2000))
    with pytest.raises(PourEnvError, match="unknown extra camera"):
        gym.make("gym_pour/PourFranka-v0", extra_cameras=("top_secret",))
    env.close()
