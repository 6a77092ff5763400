"""Who touches the object, from the plant's contact results (the outcome's ground truth).

:class:`ObjectContactForces` reads the plant's ``contact_results`` every sample and
reports, per named group of bodies (e.g. the receiver's left finger, the giver's palm,
the floor), the magnitude of the total contact force that group applies to the object.
Nothing here is seen by a controller: it is what the outcome of a run is judged on
(:mod:`handover_drake.scenario.outcome`).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import LeafSystem

from handover_drake.errors import HandoverError


def object_contact_forces(pairs, object_index: int, groups) -> np.ndarray:
    """Magnitude of the total contact force each group of bodies applies to the object, N.

    ``pairs`` is an iterable of ``(body_a, body_b, f_Bc_W)``: body indices of a contact
    pair and the force on body B at the contact point (world frame, N; the force on A
    is its opposite). ``groups`` is a sequence of sets of body indices. Returns a
    ``(len(groups),)`` array: ``|Σ f|`` over the pairs between the object and a body of
    the group, the force being the one on the object.
    """
    totals = np.zeros((len(groups), 3))
    for a, b, f in pairs:
        if a == object_index:
            other, f_obj = b, -np.asarray(f, float)
        elif b == object_index:
            other, f_obj = a, np.asarray(f, float)
        else:
            continue
        for i, group in enumerate(groups):
            if other in group:
                totals[i] += f_obj
    return np.linalg.norm(totals, axis=1)


def contact_pairs(results: ContactResults):
    """``(body_a, body_b, f_Bc_W)`` of every point and hydroelastic contact in ``results``.

    Hydroelastic contacts are added by :meth:`ObjectContactForces.forces`.
    """
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        yield int(info.bodyA_index()), int(info.bodyB_index()), info.contact_force()


class ObjectContactForces(LeafSystem):
    """Contact force magnitudes on the object, per named group of bodies, sampled.

    ``groups`` maps a name to a list of bodies of ``plant``; the output's entries are in
    the order of ``groups`` (:attr:`names`). With point contact (the station's model)
    every contact is a point pair; hydroelastic contacts are counted through their
    geometries' bodies.

    Input ports:
        contact_results: the plant's ``get_contact_results_output_port()``.

    Output ports:
        forces (len(groups)): ``|Σ f|`` on the object from each group, N.
    """

    def __init__(self, plant, object_body, groups: dict, period: float):
        super().__init__()
        if not groups:
            raise HandoverError("ObjectContactForces needs at least one group of bodies")
        self.names = tuple(groups)
        self._object = int(object_body.index())
        self._groups = [frozenset(int(b.index()) for b in bodies) for bodies in groups.values()]
        if any(self._object in g for g in self._groups):
            raise HandoverError("the object itself cannot be in a contact group")
        self._geometry_body = {
            g: b
            for b in range(plant.num_bodies())
            for g in plant.GetCollisionGeometriesForBody(plant.get_body(BodyIndex(b)))
        }
        self._results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())
        )
        self._state = self.DeclareDiscreteState(len(self.names))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("forces", self._state)

    def forces(self, results: ContactResults) -> np.ndarray:
        """The group force magnitudes of one ``ContactResults``, N."""
        pairs = list(contact_pairs(results))
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            a = self._geometry_body.get(surface.id_M())
            b = self._geometry_body.get(surface.id_N())
            if a is not None and b is not None:
                # F_Ac_W is the force on the body of geometry M; as a force on N: negate.
                pairs.append((a, b, -np.asarray(info.F_Ac_W().translational())))
        return object_contact_forces(pairs, self._object, self._groups)

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector().SetFromVector(
            self.forces(self._results.Eval(context))
        )

