"""One router per resource; `ROUTERS` lists them in the order the app mounts them."""
