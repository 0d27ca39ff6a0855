"""Small deterministic nodes that stand in for the hosts in recording and viewer tests."""

import numpy as np

import messages as m
from runtime.node import Context, Node
from messages.samples import sample_messages


class MovingRobot(Node):
    """robot_host stand-in: odometry along +x at 0.5 m/s (30 Hz), robot state (50 Hz), depth (10 Hz)."""

    host = "robot_host"

    def setup(self, ctx: Context) -> None:
        samples = sample_messages(depth_shape=(24, 32))
        odom, state, depth = ctx.publisher("state/odom"), ctx.publisher("state/robot"), ctx.publisher("sensors/depth")

        def put_odom(now_s: float) -> None:
            odom.put(m.Odometry(position_m=np.array([0.5 * now_s, 0.0, 1.0]),
                                orientation_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
                                lin_vel_world_mps=np.array([0.5, 0.0, 0.0]),
                                ang_vel_body_radps=np.zeros(3)))

        def put_state(now_s: float) -> None:
            msg = samples["hcnav.RobotState"]
            state.put(m.RobotState(**{**m.codec.fields_of(msg), "walking_height_m": 0.9 + 0.05 * np.sin(now_s)}))

        def put_depth(now_s: float) -> None:
            frame = samples["hcnav.DepthFrame"]
            depth_m = (frame.depth_m + np.float32(0.01 * now_s)).astype(np.float32)
            depth.put(m.DepthFrame(**{**m.codec.fields_of(frame), "depth_m": depth_m}))

        ctx.periodic("odom", 30.0, put_odom)
        ctx.periodic("state", 50.0, put_state)
        ctx.periodic("depth", 10.0, put_depth)


class Mapper(Node):
    """perception_host stand-in: a 2 Hz grid with +inf (nothing overhead) and a ceiling that lowers."""

    host = "perception_host"

    def setup(self, ctx: Context) -> None:
        grid = ctx.publisher("map/grid")
        self.sent = 0

        def put_grid(now_s: float) -> None:
            heights = np.full((6, 8), np.inf, dtype=np.float32)
            heights[2:4, 3:6] = np.float32(1.2 - 0.1 * now_s)
            classes = np.ones((6, 8), dtype=np.uint8)
            classes[2:4, 3:6] = m.CellClass.HEIGHT_CONSTRAINED
            classes[0, :] = m.CellClass.OBSTACLE
            grid.put(m.MapGrid(origin_xy_m=np.array([-1.0, -1.5]), resolution_m=0.5,
                               admissible_height_m=heights, cell_class=classes, depth_stamp_s=now_s))
            if self.sent == 1:
                ctx.event(m.EventKind.INFO, m.Severity.INFO, "second grid")
            self.sent += 1

        ctx.periodic("grid", 2.0, put_grid)


class Follower(Node):
    """planning_host stand-in: every input message becomes a command from it and the latest state."""

    host = "planning_host"

    def setup(self, ctx: Context) -> None:
        cmd = ctx.publisher("control/cmd")
        self.x_m, self.ceiling_m, self.depth_stamp_s = 0.0, 1.3, None

        def on_odom(msg, head):
            self.x_m = float(msg.position_m[0])
            publish()

        def on_grid(msg, head):
            finite = msg.admissible_height_m[np.isfinite(msg.admissible_height_m)]
            self.ceiling_m = float(np.clip(finite.min() - 0.1, 0.3, 1.3)) if finite.size else 1.3
            publish()

        def on_depth(msg, head):
            self.depth_stamp_s = head.stamp_s
            publish()

        def on_state(msg, head):
            publish(yaw_rate=float(np.clip(msg.walking_height_m - 0.9, -1.0, 1.0)))

        def publish(yaw_rate=0.0):
            cmd.put(m.WalkCommand(vx_mps=float(np.clip(1.0 - 0.2 * self.x_m, -1.0, 1.0)), vy_mps=0.0,
                                  qz_m=self.ceiling_m, yaw_rate_radps=yaw_rate,
                                  depth_stamp_s=self.depth_stamp_s))

        ctx.subscribe("state/odom", on_odom)
        ctx.subscribe("map/grid", on_grid)
        ctx.subscribe("sensors/depth", on_depth)
        ctx.subscribe("state/robot", on_state)


class Planner(Node):
    """A second planning stand-in: global path, local plan (with h_min) and reactive plan at 2 Hz."""

    host = "operator"  # any host name other than planning_host, which Follower uses

    def setup(self, ctx: Context) -> None:
        glob, local, reactive = (ctx.publisher(n) for n in ("nav/global_path", "nav/local_plan", "nav/reactive_plan"))

        def plan(now_s: float) -> None:
            x = 0.5 * now_s
            glob.put(m.GlobalPath(m.PathStatus.OK, np.array([[x, 0.0], [x + 1.0, 0.3], [3.0, 0.5]]),
                                  np.array([x + 1.0, 0.3]), np.array([3.0, 0.5]), 3.0))
            t_s = now_s + np.linspace(0.0, 1.2, 9)
            states = np.zeros((9, 8))
            states[:, 0], states[:, 1], states[:, 2] = x + np.linspace(0, 0.6, 9), np.linspace(0, 0.2, 9), 0.9
            local.put(m.LocalPlan(m.PlanStatus.OK, t_s, states, np.zeros((9, 4)), states[::2, :2].copy(),
                                  states[-1], 1.05, 0.1, "ipopt"))
            reactive.put(m.ReactivePlan(m.PlanStatus.OK, t_s[:7], states[:7], np.zeros((7, 4)), states[6],
                                        0.01, "ipopt"))

        ctx.periodic("plan", 2.0, plan)


class Sampler(Node):
    """planning_host stand-in driven by its own 10 Hz tick: each tick commands the latest grid's ceiling.

    Its ticks coincide exactly with some stamps of the 2 Hz grid (0 s and 0.5 s), so what it
    commands at those times depends on whether the grid or the tick came first."""

    host = "planning_host"

    def setup(self, ctx: Context) -> None:
        cmd = ctx.publisher("control/cmd")
        grid = ctx.subscribe("map/grid")

        def tick(now_s: float) -> None:
            msg = grid.get()
            ceiling = 1.3 if msg is None else float(np.nanmin(np.where(
                np.isfinite(msg.admissible_height_m), msg.admissible_height_m, np.nan)))
            cmd.put(m.WalkCommand(vx_mps=0.3, vy_mps=0.0, qz_m=min(ceiling, 1.3), yaw_rate_radps=0.0,
                                  depth_stamp_s=None if msg is None else msg.depth_stamp_s))

        ctx.periodic("reactive", 10.0, tick)
