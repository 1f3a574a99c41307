"""The shared-mode engine: the loads of one tank under one motion, fitted with common poles.

For one tank rocked in one motion, the force and moment channels are outputs of one linear
system driven by the attitude, so their transfer functions share the poles (the slosh modes).

- :mod:`ident.fit.group.model`: the model, in partial fractions over the shared poles, and its types;
- :mod:`ident.fit.group.problem`: the pole fit as a least-squares problem (variable projection);
- :mod:`ident.fit.group.solve`: the two-stage fit;
- :mod:`ident.fit.group.selection`: the structure, chosen by honest cross-validation;
- :mod:`ident.fit.group.uncertainty`: the joint covariance and each channel's band;
- :mod:`ident.fit.group.documents`: the model documents of a group.
"""
