// ArUco markers through OpenCV 4.6's contrib aruco module.
#include "calib/markers.h"

#include <fmt/format.h>

#include <opencv2/aruco.hpp>
#include <opencv2/imgproc.hpp>

#include "util/error.h"

namespace fusedep {

namespace {

struct NamedDictionary {
  const char* name;
  cv::aruco::PREDEFINED_DICTIONARY_NAME id;
};

constexpr NamedDictionary kDictionaries[] = {
    {"DICT_4X4_50", cv::aruco::DICT_4X4_50}, {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
    {"DICT_5X5_50", cv::aruco::DICT_5X5_50}, {"DICT_5X5_100", cv::aruco::DICT_5X5_100},
    {"DICT_6X6_50", cv::aruco::DICT_6X6_50}, {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
};

cv::Ptr<cv::aruco::Dictionary> Dictionary(const std::string& name) {
  for (const NamedDictionary& d : kDictionaries)
    if (name == d.name) return cv::aruco::getPredefinedDictionary(d.id);
  throw Error(
      fmt::format("unknown ArUco dictionary '{}' (known: DICT_4X4_50, DICT_4X4_100, "
                  "DICT_5X5_50, DICT_5X5_100, DICT_6X6_50, DICT_6X6_100)",
                  name));
}

}  // namespace

bool IsKnownDictionary(const std::string& name) {
  for (const NamedDictionary& d : kDictionaries)
    if (name == d.name) return true;
  return false;
}

int DictionarySize(const std::string& dictionary) { return Dictionary(dictionary)->bytesList.rows; }

std::vector<bool> MarkerCells(const std::string& dictionary, int id, int* side) {
  const auto dict = Dictionary(dictionary);
  if (id < 0 || id >= dict->bytesList.rows)
    throw Error(fmt::format("marker id {} is not in {} (0 to {})", id, dictionary,
                            dict->bytesList.rows - 1));
  const int n = dict->markerSize + 2;
  cv::Mat img;
  dict->drawMarker(id, n, img, 1);  // one pixel per cell, black border of one cell
  std::vector<bool> cells(static_cast<std::size_t>(n * n));
  for (int r = 0; r < n; ++r)
    for (int c = 0; c < n; ++c)
      cells[static_cast<std::size_t>(r * n + c)] = img.at<uchar>(r, c) < 128;
  *side = n;
  return cells;
}

std::vector<DetectedMarker> DetectMarkers(const cv::Mat& image, const std::string& dictionary) {
  const auto dict = Dictionary(dictionary);
  cv::Mat grey;
  if (image.channels() == 3)
    cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  else
    grey = image;
  auto params = cv::aruco::DetectorParameters::create();
  params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_SUBPIX;
  std::vector<std::vector<cv::Point2f>> corners, rejected;
  std::vector<int> ids;
  cv::aruco::detectMarkers(grey, dict, corners, ids, params, rejected);
  std::vector<DetectedMarker> out;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    DetectedMarker m;
    m.id = ids[i];
    for (int k = 0; k < 4; ++k)
      m.corners[static_cast<std::size_t>(k)] = corners[i][static_cast<std::size_t>(k)];
    out.push_back(m);
  }
  return out;
}

}  // namespace fusedep
