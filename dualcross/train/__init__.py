"""Training: the method table, the objective, data for a run, the one training loop, checkpoints.

Import-light on purpose: ``dualcross.train.methods`` is read by the config validator, so this
package's ``__init__`` imports nothing.
"""
