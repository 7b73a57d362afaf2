"""Names every stage shares: ANYmal C's legs and joints, and the postures a design is held in.

One definition each; every module imports them from here.
"""

#: ANYmal C's legs: left front, right front, left hind, right hind (the URDF's link and joint prefixes)
LEGS: tuple[str, ...] = ("LF", "RF", "LH", "RH")
#: a leg's joints from the base: hip abduction/adduction, hip flexion/extension, knee flexion/extension
JOINTS: tuple[str, ...] = ("HAA", "HFE", "KFE")
#: the 12 actuated joints in the URDF's (and the MJCF's, and the load logs') order, e.g. ``LF_KFE``
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{j}" for leg in LEGS for j in JOINTS)
#: postures the scenario engine holds (kneedesign.sim.postures): standing on the feet, crawling on the
#: knees (the paper's Fig. 1), and a low crouch on the feet
POSTURES: tuple[str, ...] = ("stand", "crawl", "crouch")

__all__ = ["JOINTS", "JOINT_NAMES", "LEGS", "POSTURES"]
