"""Built-in energy terms; importing this package registers them."""
