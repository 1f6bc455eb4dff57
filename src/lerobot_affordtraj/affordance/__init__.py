"""Dynamic affordance: SE(3) maths, propagation of the anchor contact point (and, next, memory, retrieval,
contact transfer)."""
