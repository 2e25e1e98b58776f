"""A Protocol 2.0 emulator of a chain of DYNAMIXEL X-series servos on a pseudo-terminal.

Modules, one concept each::

    protocol       packets: CRC-16, byte stuffing, builders, the incremental parser
    control_table  per-model control tables (XM430-W350/-W210, XL430-W250, XL330-M288,
                   XC330-M288): addresses, sizes, access, EEPROM/RAM, defaults, ranges
    servo          one virtual servo: memory, access rules, shutdown, watchdog, reboot, reset
    shafts         the ShaftModel interface and ProfileShafts (the default physics)
    mjcf           an MJCF arm's servo-driven joints: addresses, position and _ff actuators
    mujoco_shafts  MujocoShafts: the chain's shafts are the joints of a MuJoCo arm
    shared_shafts  one physics world shared by several chains (a robot on several buses)
    bus            Chain: the servos behind a pty, served in a thread, answering only at
                   its servos' baud; chain_with_physics
    faults         Faults: scriptable fault injection with counters
    hand           the scripted hand: servos without torque follow a recorded path
    options        the command-line options of physics, bus, clock and faults, their
                   set-up and serving (shared with ``trajgen emulate``)
    __main__       ``python -m sim.dynamixel --servo ID:MODEL ...``: the servos on the line

Typical use from a test (in the same process, open a port that sleeps while it waits:
see :mod:`sim.dynamixel.bus`)::

    from sim.dynamixel import Chain
    with Chain([(1, "XM430-W350"), (2, "XL430-W250")], return_delay=0) as chain:
        port = dynamixel_sdk.PortHandler(chain.port_path)
        chain.faults.drop_replies(0.01, seed=1)
"""

from .bus import Chain, ServoSpec, chain_with_physics
from .control_table import MODELS, Item, Model, get_model
from .faults import Faults
from .servo import HardwareError, Servo
from .shafts import ProfileShafts, ShaftModel

__all__ = ["Chain", "ServoSpec", "chain_with_physics", "MODELS", "Item", "Model", "get_model",
           "Faults", "HardwareError", "Servo", "ProfileShafts", "ShaftModel", "MujocoShafts"]


def __getattr__(name):
    if name == "MujocoShafts":  # imports mujoco: only when asked for
        from .mujoco_shafts import MujocoShafts
        return MujocoShafts
    raise AttributeError(name)
