"""
A Foxglove layout for a bag of the loop: attitude, rate, torque and mu plots.

    python -m attitude_ftc.foxglove_layout --write config/foxglove/attitude_loop.json
    python -m attitude_ftc.foxglove_layout --check config/foxglove/attitude_loop.json

The layout (installed as share/attitude_ftc/foxglove/attitude_loop.json; how to open it:
docs/ROS_launch_record.md, "Plotting a bag in Foxglove") has four Plot panels in a 2 x 2
grid, each path a message path ``/<topic>.<field>`` of a topic the recorder writes
(:data:`attitude_ftc.bag.TOPICS`, absolute names: a bag of a loop in the global
namespace):

* attitude: the true attitude quaternion (x, y, z, w) and |delta sigma| of the controller;
* rate: the true body rate (x, y, z, rad/s) and |delta omega|;
* torque: the commanded torque (x, y, z, N m) and its norm;
* mu: the gain schedule mu(t) and t_go.

Every path is plotted against the message's log time in the bag, which the recorder sets
to the header stamp for stamped messages and to its sim-time receive time for the others
(docs/ROS_launch_record.md, "Timestamps"): one time axis, simulated time from 0 in a
lockstep run. A bag of ``python -m attitude_ftc.simulate --bag`` has the truth, estimate
and torque topics but no controller/* ones: its mu panel stays empty.
"""
import argparse
import json
import sys

#: panel id -> (title, [(message path, label)]); the paths' topics are checked against
#: the recorder's table and their fields against the message types (test_foxglove_layout)
PANELS = (
    ('Plot!attitude', 'attitude (true quaternion, |delta sigma|)', (
        ('/truth/attitude.quaternion.x', 'q_x'),
        ('/truth/attitude.quaternion.y', 'q_y'),
        ('/truth/attitude.quaternion.z', 'q_z'),
        ('/truth/attitude.quaternion.w', 'q_w'),
        ('/controller/attitude_error_norm.data', '|delta sigma|'))),
    ('Plot!rate', 'body rate [rad/s] (true, |delta omega|)', (
        ('/truth/angular_velocity.vector.x', 'omega_x'),
        ('/truth/angular_velocity.vector.y', 'omega_y'),
        ('/truth/angular_velocity.vector.z', 'omega_z'),
        ('/controller/rate_error_norm.data', '|delta omega|'))),
    ('Plot!torque', 'commanded torque [N m]', (
        ('/cmd/torque.vector.x', 'u_x'),
        ('/cmd/torque.vector.y', 'u_y'),
        ('/cmd/torque.vector.z', 'u_z'),
        ('/controller/torque_norm.data', '|u|'))),
    ('Plot!mu', 'gain schedule mu(t), t_go [s]', (
        ('/controller/mu.data', 'mu'),
        ('/controller/t_go.data', 't_go'))),
)


def _plot(title, paths):
    return {
        'title': title,
        'paths': [{'value': value, 'label': label, 'enabled': True,
                   'timestampMethod': 'receiveTime'} for value, label in paths],
        'showXAxisLabels': True,
        'showYAxisLabels': True,
        'showLegend': True,
        'legendDisplay': 'floating',
        'showPlotValuesInLegend': False,
        'isSynced': True,
        'xAxisVal': 'timestamp',
        'sidebarDimension': 240,
    }


def layout():
    """Return the layout as a dict (Foxglove's layout JSON: configById + a mosaic)."""
    ids = [p[0] for p in PANELS]
    return {
        'configById': {pid: _plot(title, paths) for pid, title, paths in PANELS},
        'globalVariables': {},
        'userNodes': {},
        'playbackConfig': {'speed': 1},
        'layout': {
            'direction': 'row',
            'first': {'direction': 'column', 'first': ids[0], 'second': ids[1],
                      'splitPercentage': 50},
            'second': {'direction': 'column', 'first': ids[2], 'second': ids[3],
                       'splitPercentage': 50},
            'splitPercentage': 50,
        },
    }


def text():
    """Return the layout file's text."""
    return json.dumps(layout(), indent=2) + '\n'


def message_paths():
    """Return every (topic, field path) the layout plots, e.g. ('/cmd/torque', 'vector.x')."""
    out = []
    for _, _, paths in PANELS:
        for value, _ in paths:
            topic, _, field = value.partition('.')
            out.append((topic, field))
    return out


def main(argv=None):
    p = argparse.ArgumentParser(prog='python -m attitude_ftc.foxglove_layout',
                                description=__doc__.strip().splitlines()[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument('--write', metavar='PATH', help='write the layout file')
    g.add_argument('--check', metavar='PATH', help='exit 1 if the file differs')
    a = p.parse_args(argv)
    if a.write:
        with open(a.write, 'w') as f:
            f.write(text())
        return 0
    try:
        with open(a.check) as f:
            same = f.read() == text()
    except OSError as exc:
        print('foxglove_layout: cannot read %s: %s' % (a.check, exc.strerror),
              file=sys.stderr)
        return 2
    if not same:
        print('foxglove_layout: %s is out of date; run python -m '
              'attitude_ftc.foxglove_layout --write %s' % (a.check, a.check), file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
