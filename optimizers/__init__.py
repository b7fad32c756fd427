"""Built-in optimizers; importing this package registers them."""
