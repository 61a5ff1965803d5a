"""The robot models a spec can name (`robot.model`), and the robot of a run."""

from neuralpd.robots import urdf, youbot

SPECS = (youbot.Spec, urdf.Spec)


def build_robot(spec):
    """The Robot of a robot spec (model youbot or urdf)."""
    if spec.model == "youbot":
        from neuralpd.robots.youbot_robot import YoubotRobot

        return YoubotRobot(spec)
    return urdf.UrdfRobot(spec)
