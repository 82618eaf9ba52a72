// Python binding of GPG (ten Pas et al., the candidate generator of GPD), compiled against the
// GPG sources of the grasp-pose-generator 1.0.1 source distribution by tools/peers/install.sh.
//
// It replaces that package's own binding (src/py_generate_grasp_from_gpg.cpp), whose
// generate_grasps() it keeps, and adds what a fair comparison needs:
//  - generate_grasps_at(points, samples, ...): GPG's own preprocessing (statistical outliers,
//    3 mm voxels, normals) and hand search, at sample points the caller chooses (GPD's
//    CloudCamera::setSamples path). The shipped binding samples with pcl::RandomSample seeded by
//    the clock, so no two runs agree; here the caller's seeded draw decides.
//  - the hand geometry and threads as arguments rather than a file;
//  - each candidate's antipodal labels (GPG's Antipodal::evaluateGrasp, computed in the hand
//    search but not exposed by the shipped binding) and its sample point.
// The GPG sources themselves are compiled unchanged.
#include <gpg/candidates_generator.h>
#include <gpg/cloud_camera.h>
#include <gpg/config_file.h>
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <ctime>
#include <thread>

namespace py = pybind11;

namespace {

struct HandParams {
  double finger_width, hand_outer_diameter, hand_depth, hand_height, init_bite;
};

std::vector<Grasp> run(const Eigen::MatrixXf &pc, const Eigen::Matrix3Xd *samples, int num_samples,
                       const HandParams &hand, int num_threads, bool remove_outliers, bool voxelize,
                       bool show_grasp) {
  CandidatesGenerator::Parameters generator_params;
  HandSearch::Parameters hand_search_params;
  hand_search_params.finger_width_ = hand.finger_width;
  hand_search_params.hand_outer_diameter_ = hand.hand_outer_diameter;
  hand_search_params.hand_depth_ = hand.hand_depth;
  hand_search_params.hand_height_ = hand.hand_height;
  hand_search_params.init_bite_ = hand.init_bite;
  // GPD's defaults, as the shipped binding sets them.
  hand_search_params.nn_radius_frames_ = 0.01;
  hand_search_params.num_orientations_ = 8;
  hand_search_params.num_samples_ = num_samples;
  hand_search_params.num_threads_ = num_threads > 0 ? num_threads : std::thread::hardware_concurrency();
  hand_search_params.rotation_axis_ = 2;

  generator_params.num_samples_ = hand_search_params.num_samples_;
  generator_params.num_threads_ = hand_search_params.num_threads_;
  generator_params.max_grasp_num_ = 0;
  generator_params.plot_grasps_ = show_grasp;
  generator_params.plot_normals_ = false;
  generator_params.remove_statistical_outliers_ = remove_outliers;
  generator_params.voxelize_ = voxelize;
  generator_params.workspace_ = std::vector<double>{-10.0, 10.0, -10.0, 10.0, -10.0, 10.0};

  Eigen::Matrix3Xd view_points(3, 1);
  view_points << 0.0, 0.0, 0.0;  // the camera at the cloud's origin: normals face it
  PointCloudRGBA::Ptr cloud(new PointCloudRGBA);
  pcl::PointXYZRGBA p;
  for (long i = 0; i < pc.rows(); ++i) {
    p.x = pc(i, 0);
    p.y = pc(i, 1);
    p.z = pc(i, 2);
    cloud->push_back(p);
  }
  CloudCamera cloud_camera(cloud, 0, view_points);
  if (samples != nullptr) cloud_camera.setSamples(*samples);
  CandidatesGenerator generator(generator_params, hand_search_params);
  generator.preprocessPointCloud(cloud_camera);
  return generator.generateGraspCandidates(cloud_camera);
}

}  // namespace

// The shipped binding's function, as it was: a gripper file, samples drawn by GPG (clock-seeded).
std::vector<Grasp> generate_grasps(Eigen::MatrixXf &pc, int num_samples, bool show_grasp,
                                   std::string gripper_config_file) {
  std::srand(std::time(nullptr));
  ConfigFile config_file(gripper_config_file);
  HandParams hand{config_file.getValueOfKey<double>("finger_width", 0.01),
                  config_file.getValueOfKey<double>("hand_outer_diameter", 0.12),
                  config_file.getValueOfKey<double>("hand_depth", 0.06),
                  config_file.getValueOfKey<double>("hand_height", 0.02),
                  config_file.getValueOfKey<double>("init_bite", 0.01)};
  return run(pc, nullptr, num_samples, hand, 0, true, true, show_grasp);
}

std::vector<Grasp> generate_grasps_at(const Eigen::MatrixXf &pc, const Eigen::MatrixXd &samples,
                                      double finger_width, double hand_outer_diameter, double hand_depth,
                                      double hand_height, double init_bite, int num_threads,
                                      bool remove_outliers, bool voxelize) {
  if (samples.cols() != 3) throw std::invalid_argument("samples must be an (S, 3) array");
  if (pc.cols() != 3) throw std::invalid_argument("points must be an (M, 3) array");
  Eigen::Matrix3Xd s = samples.transpose();
  py::gil_scoped_release release;
  HandParams hand{finger_width, hand_outer_diameter, hand_depth, hand_height, init_bite};
  return run(pc, &s, static_cast<int>(samples.rows()), hand, num_threads, remove_outliers, voxelize,
             false);
}

PYBIND11_MODULE(grasp_pose_generator, m) {
  m.doc() = "GPG, the grasp candidate generator of GPD (ten Pas et al.), with qd-stack's binding";
  m.def("generate_grasps", &generate_grasps);
  m.def("generate_grasps_at", &generate_grasps_at, py::arg("points"), py::arg("samples"),
        py::arg("finger_width"), py::arg("hand_outer_diameter"), py::arg("hand_depth"),
        py::arg("hand_height"), py::arg("init_bite") = 0.01, py::arg("num_threads") = 0,
        py::arg("remove_outliers") = true, py::arg("voxelize") = true);
  py::class_<Grasp>(m, "Grasp")
      .def(py::init<>())
      .def("get_grasp_bottom", &Grasp::getGraspBottom, "the centre of the hand's base, between the fingers")
      .def("get_grasp_top", &Grasp::getGraspTop, "the centre between the fingertips")
      .def("get_grasp_surface", &Grasp::getGraspSurface, "get grasp surface")
      .def("get_grasp_approach", &Grasp::getApproach, "the approach direction")
      .def("get_grasp_binormal", &Grasp::getBinormal, "the closing direction")
      .def("get_grasp_axis", &Grasp::getAxis, "the hand axis (approach x binormal)")
      .def("get_grasp_width", &Grasp::getGraspWidth,
           "GPG's width: the closing region's points' extent along row 0 of its hand frame (the approach)")
      .def("get_sample", &Grasp::getSample, "the sample point the hand was found at")
      .def("is_full_antipodal", &Grasp::isFullAntipodal, "GPG's antipodal test: both fingers")
      .def("is_half_antipodal", &Grasp::isHalfAntipodal, "GPG's antipodal test: indeterminate or full");
}
