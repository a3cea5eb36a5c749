"""The robot model: parameters (`robot`), kinematics and the legs' inverse geometry
(`kinematics`), inverse dynamics and the impact in array form (`dynamics`) and in the
scalar form a batch runs fastest in (`ssp_kernel`, `trig`), inverse dynamics with any
set of ground contacts (`contacts`), linear drives' geometry (`drives`), friction
models beyond a constant Coulomb term (`friction`).
docs/dynamics.md, docs/contacts.md, docs/drives.md, docs/friction.md."""

from .contacts import ContactImpact as ContactImpact
from .contacts import ContactWrench as ContactWrench
from .contacts import contact_conditions as contact_conditions
from .contacts import contact_impact as contact_impact
from .contacts import contact_inverse_dynamics as contact_inverse_dynamics
from .contacts import contact_jacobian as contact_jacobian
from .drives import DRIVE_BODIES as DRIVE_BODIES
from .drives import LinearDrive as LinearDrive
from .drives import check_drive as check_drive
from .drives import drive_length as drive_length
from .drives import mirrored_drive as mirrored_drive
from .drives import moment_arms as moment_arms
from .drives import screw_drive_joule as screw_drive_joule
from .dynamics import Impact as Impact
from .dynamics import SSPWrench as SSPWrench
from .dynamics import coriolis_forces as coriolis_forces
from .dynamics import energy as energy
from .dynamics import generalized_forces as generalized_forces
from .dynamics import gravity_forces as gravity_forces
from .dynamics import impact as impact
from .dynamics import joint_angles as joint_angles
from .dynamics import joint_matrix as joint_matrix
from .dynamics import mass_matrix as mass_matrix
from .dynamics import relabel as relabel
from .friction import extra_power as extra_power
from .friction import gear_loads as gear_loads
from .kinematics import POINTS as POINTS
from .kinematics import LegIK as LegIK
from .kinematics import leg_inverse_geometry as leg_inverse_geometry
from .kinematics import points as points
from .kinematics import ssp_coordinates as ssp_coordinates
from .robot import JOINTS as JOINTS
from .robot import Actuators as Actuators
from .robot import Friction as Friction
from .robot import Robot as Robot
from .robot import hydroid as hydroid
from .robot import hydroid_actuators as hydroid_actuators
from .robot import stack as stack
from .ssp_kernel import ssp_inverse_dynamics as ssp_inverse_dynamics
