"""All training losses, as pure functions; :class:`LossWeights` says how a run mixes them."""

from kinpred.losses.terms import (VELOCITY_NORMS, LossWeights, diffusion_mse, fk_position_loss, fk_velocity_loss,
                                  geodesic_loss, link_length_loss, per_token_l2, root_position_loss, token_matrix,
                                  velocity_loss)

__all__ = ["LossWeights", "VELOCITY_NORMS", "diffusion_mse", "fk_position_loss", "fk_velocity_loss",
           "geodesic_loss", "link_length_loss", "per_token_l2", "root_position_loss", "token_matrix", "velocity_loss"]
