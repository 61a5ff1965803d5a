"""Robots: the youBot (geometry, compiled closed form, DH reference, Pinocchio from its DH table) and
any robot from a URDF (Pinocchio's loader), behind robots.model.Robot; registry.py picks one."""
