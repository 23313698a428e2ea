"""Regenerate the paper's tables and figures and granflow's reports.

``python -m granflow.reproduce collisions --out docs`` writes the collision
lab's part of Ji & Shen (2006): Table 1, Figs. 1 and 2, the Eq. 6 check and
the speed-against-error study of the fixed-step integrator.
"""
