"""The mechanical-model engine: one tank under one motion as an equivalent mechanical model
(a fixed mass and slosh masses on springs), fitted jointly to the tank's loads.

- :mod:`ident.models.mechanical`: the model, its conventions and equations, the loads it implies;
- :mod:`ident.fit.emm.solve`: the joint fit (variable projection) and its covariance;
- :mod:`ident.fit.emm.documents`: the model documents of a tank under a motion.
"""
