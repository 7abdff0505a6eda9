#include "print/path.h"

#include <fmt/format.h>

#include "image/image.h"
#include "util/error.h"

namespace fusedep {

Path::Path(std::string name, int width, int height, std::vector<std::int64_t> order)
    : name_(std::move(name)), width_(width), height_(height), order_(std::move(order)) {
  step_of_.assign(order_.size(), -1);
  for (std::size_t s = 0; s < order_.size(); ++s)
    step_of_[order_[s]] = static_cast<std::int64_t>(s);
}

Path Path::Serpentine(int width, int height) {
  CheckImageSize(width, height, "print path");
  std::vector<std::int64_t> order;
  order.reserve(static_cast<std::size_t>(width) * height);
  for (int r = 0; r < height; ++r) {
    for (int k = 0; k < width; ++k) {
      const int c = (r % 2 == 0) ? k : width - 1 - k;
      order.push_back(static_cast<std::int64_t>(r) * width + c);
    }
  }
  return Path("serpentine", width, height, std::move(order));
}

}  // namespace fusedep
