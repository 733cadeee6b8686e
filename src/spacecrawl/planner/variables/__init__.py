"""Decision-variable families: body splines, phase switch times, EE motion and force, thrust."""
