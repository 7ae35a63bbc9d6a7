"""Running deployments: Lava processes, the streaming split runtime."""
