// The Kinect v1's axial depth noise (Nguyen, Izadi & Lovell 2012): the synthetic room adds it,
// tracking weights its point-to-plane rows by it. Twin of `cpu::tracking::depth_sigma`.

// The noise's standard deviation at depth z, m.
float depth_sigma(float z) {
    return 0.0012 + 0.0019 * (z - 0.4) * (z - 0.4);
}
