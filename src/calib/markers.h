// ArUco fiducial markers (OpenCV's contrib aruco module): the black cells of a marker, and their
// detection in a scan with the homography from plate millimetres to scan pixels.
#pragma once
#include <array>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace fusedep {

// The dictionaries a layout may name (OpenCV's predefined 4x4, 5x5 and 6x6 ones).
bool IsKnownDictionary(const std::string& name);
// The marker's cells including the one-cell black border: side = bits + 2, row-major from the
// top row, true where the cell is black. Throws Error for an unknown dictionary or id.
std::vector<bool> MarkerCells(const std::string& dictionary, int id, int* side);
// How many markers the dictionary holds.
int DictionarySize(const std::string& dictionary);

struct DetectedMarker {
  int id = 0;
  std::array<cv::Point2f, 4> corners;  // ArUco order, image pixels
};

// Every marker of the dictionary found in the 8-bit BGR or grey image (sub-pixel corners).
std::vector<DetectedMarker> DetectMarkers(const cv::Mat& image, const std::string& dictionary);

}  // namespace fusedep
