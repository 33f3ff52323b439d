"""jaxtyping aliases for the shapes used throughout (r rules, n states, m inputs,
p disturbances, q performance outputs)."""

from jaxtyping import Array, Float

State = Float[Array, " n"]
Input = Float[Array, " m"]
Disturbance = Float[Array, " p"]
Output = Float[Array, " q"]
Memberships = Float[Array, " r"]
RuleA = Float[Array, "r n n"]
RuleB1 = Float[Array, "r n m"]
RuleB2 = Float[Array, "r n p"]
RuleC = Float[Array, "r q n"]
RuleD = Float[Array, "r q m"]
Gains = Float[Array, "r m n"]
Surfaces = Float[Array, "r m n"]
