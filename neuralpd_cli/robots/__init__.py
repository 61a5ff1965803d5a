"""youBot kinematics: geometry, an analytic (compiled) path, a DH reference path and a Pinocchio path."""
