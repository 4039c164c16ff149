"""Every force of the seed, one class per law. Subclass [``Force``][inertia.forces.base.Force] for your own."""
from .aero import AeroDrag
from .anchor import Anchor
from .base import Force, blocks_to_csr
from .drag import Drag
from .gravity import Gravity, MutualGravity, PointGravity
from .repulsion import Repulsion
from .springs import Springs, critical_damping

#: scene ``type`` name -> class: the scene loader builds each ``[[forces]]`` table with ``cls.from_scene``
FORCE_TYPES = {cls.type_name: cls for cls in (Gravity, PointGravity, MutualGravity, Drag, AeroDrag, Springs,
                                                 Anchor, Repulsion)}

__all__ = ["Force", "Gravity", "PointGravity", "MutualGravity", "Drag", "AeroDrag", "Springs", "Anchor",
           "Repulsion", "critical_damping", "blocks_to_csr", "FORCE_TYPES"]
