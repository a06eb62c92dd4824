"""The MuJoCo world: scooter, sidewalk, replayed pedestrians, rendering."""
