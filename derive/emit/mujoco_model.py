"""The MuJoCo model of Table 1's robot (``generated/twddr_mujoco.xml``).

The runtime writes MJCF for any robot (:func:`twddr_gen.closedloop.mjcf.mjcf_xml`, no SymPy, no
MuJoCo); this printer only commits its output for Table 1, with the banner of every
generated file as XML comments, so that the model can be read, diffed and loaded
(``mujoco.MjModel.from_xml_path``) without running anything. A test checks that the
runtime writer gives exactly this file for Table 1.
"""

from twddr_gen.closedloop.mjcf import mjcf_xml
from twddr_gen.params import DEFAULT

from .common import banner_lines

FILE = "twddr_mujoco.xml"


def render():
    """The file's text: Table 1, mu = 1, the banner as comments."""
    return mjcf_xml(DEFAULT, mu=1.0, comment_lines=banner_lines(
        f"{FILE}: the robot of Table 1 as a MuJoCo model (MJCF), friction mu = 1; "
        "written by twddr_gen.closedloop.mjcf.mjcf_xml (its docstring gives the contact settings)."))
