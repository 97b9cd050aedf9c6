"""
The attitude loop as separate node processes, for ros2 launch.

    ros2 launch attitude_ftc attitude_loop.launch.py scenario:=fig3_tracking
        [duration:=60] [params_file:=my.yaml] [overrides:="{controller.t_f: 20.0}"]
        [namespace:=sc1] [realtime:=true] [record:=run1]
    ros2 launch attitude_ftc attitude_loop.launch.py --show-args

Starts plant, estimator, controller (and the reference for a tracking scenario) with
share/attitude_ftc/config/<scenario>.yaml or the user's params_file (each node its
section, whatever the namespace: launch_plan.params_text), and the recorder when
``record`` is set. The launch ends when the plant process exits (at the duration, after
printing the convergence summary). What is started with which parameters is decided by
attitude_ftc.nodes.launch_plan.
"""
import os
import tempfile

from ament_index_python.packages import get_package_share_directory
from attitude_ftc.nodes import launch_plan
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction
from launch.actions import RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    values = {a.name: LaunchConfiguration(a.name).perform(context)
              for a in launch_plan.ARGUMENTS}
    try:
        plans = launch_plan.plan(**values)
    except ValueError as exc:
        raise RuntimeError(str(exc)) from None
    config = os.path.join(get_package_share_directory(launch_plan.PACKAGE), 'config')
    actions = []
    for p in plans:
        text = launch_plan.params_text(p, config)   # the node's section, any namespace
        files = []
        if text is not None:
            with tempfile.NamedTemporaryFile('w', prefix='attitude_ftc_%s_' % p.name,
                                             suffix='.yaml', delete=False) as f:
                f.write(text)
            files.append(f.name)
        parameters = files + ([p.overrides] if p.overrides else [])
        node = Node(package=launch_plan.PACKAGE, executable=p.executable, name=p.name,
                    namespace=p.namespace, parameters=parameters, output='screen')
        actions.append(node)
        if p.ends_launch:
            actions.append(RegisterEventHandler(OnProcessExit(
                target_action=node, on_exit=[EmitEvent(event=Shutdown(
                    reason='%s exited (duration reached)' % p.name))])))
    return actions


def generate_launch_description():
    # every argument of the plan, with its description (`--show-args` lists them)
    return LaunchDescription([
        DeclareLaunchArgument(a.name, default_value=a.default, description=a.description)
        for a in launch_plan.ARGUMENTS
    ] + [OpaqueFunction(function=_nodes)])
