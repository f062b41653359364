//! The frames of one episode in memory: what the recorder buffers, the writer stores and the
//! reader loads.

use cavenav_core::{Action, Dtype, FeatureSpec, FeatureValue};

use crate::{DatasetError, DatasetInfo};

/// One observation feature over every frame of an episode, frames back to back.
#[derive(Clone, Debug, PartialEq)]
pub enum FeatureColumn {
    /// Bytes.
    U8(Vec<u8>),
    /// Floats.
    F32(Vec<f32>),
}

impl FeatureColumn {
    fn empty(dtype: Dtype) -> Self {
        match dtype {
            Dtype::U8 => FeatureColumn::U8(Vec::new()),
            Dtype::F32 => FeatureColumn::F32(Vec::new()),
        }
    }

    /// Element type.
    pub fn dtype(&self) -> Dtype {
        match self {
            FeatureColumn::U8(_) => Dtype::U8,
            FeatureColumn::F32(_) => Dtype::F32,
        }
    }

    /// Elements over all frames.
    pub fn elements(&self) -> usize {
        match self {
            FeatureColumn::U8(v) => v.len(),
            FeatureColumn::F32(v) => v.len(),
        }
    }

    /// The bytes, when the column is `u8`.
    pub fn as_u8(&self) -> Option<&[u8]> {
        match self {
            FeatureColumn::U8(v) => Some(v),
            FeatureColumn::F32(_) => None,
        }
    }

    /// The floats, when the column is `f32`.
    pub fn as_f32(&self) -> Option<&[f32]> {
        match self {
            FeatureColumn::F32(v) => Some(v),
            FeatureColumn::U8(_) => None,
        }
    }

    /// Appends one frame's value; the caller has checked its type.
    fn push(&mut self, value: FeatureValue<'_>) {
        match (self, value) {
            (FeatureColumn::U8(column), FeatureValue::U8(v)) => column.extend_from_slice(v),
            (FeatureColumn::F32(column), FeatureValue::F32(v)) => column.extend_from_slice(v),
            _ => unreachable!("push_frame checks dtypes first"),
        }
    }
}

/// The frames of one episode: each observation feature, the applied action, the expert's
/// label (DAgger data) and each frame's tick within the episode. Columns always have one
/// entry per frame.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeFrames {
    specs: Vec<FeatureSpec>,
    columns: Vec<FeatureColumn>,
    actions: Vec<Action>,
    expert_actions: Option<Vec<Action>>,
    frame_index: Vec<i64>,
}

impl EpisodeFrames {
    /// No frame yet, with the observations and labels of `info`.
    pub fn new(info: &DatasetInfo) -> Self {
        Self {
            specs: info.observations.clone(),
            columns: info.observations.iter().map(|s| FeatureColumn::empty(s.dtype)).collect(),
            actions: Vec::new(),
            expert_actions: info.has_expert_labels().then(Vec::new),
            frame_index: Vec::new(),
        }
    }

    /// Builds frames from whole columns (what a chunk holds), checking every length.
    pub fn from_columns(
        specs: Vec<FeatureSpec>,
        columns: Vec<FeatureColumn>,
        actions: Vec<Action>,
        expert_actions: Option<Vec<Action>>,
        frame_index: Vec<i64>,
    ) -> Result<Self, DatasetError> {
        let frames = actions.len();
        if specs.len() != columns.len() {
            return Err(DatasetError::Invalid(format!("{} specs for {} columns", specs.len(), columns.len())));
        }
        for (spec, column) in specs.iter().zip(&columns) {
            if column.dtype() != spec.dtype || column.elements() != frames * spec.elements() {
                return Err(DatasetError::Invalid(format!(
                    "column `{}` holds {} x {}, {frames} frames of {:?} need {} x {}",
                    spec.name,
                    column.elements(),
                    column.dtype().name(),
                    spec.shape,
                    frames * spec.elements(),
                    spec.dtype.name()
                )));
            }
        }
        let lengths_agree = frame_index.len() == frames && expert_actions.as_ref().is_none_or(|e| e.len() == frames);
        if !lengths_agree {
            return Err(DatasetError::Invalid(format!(
                "{frames} actions, {} frame indices, {:?} expert labels",
                frame_index.len(),
                expert_actions.as_ref().map(Vec::len)
            )));
        }
        Ok(Self { specs, columns, actions, expert_actions, frame_index })
    }

    /// Appends a frame: one value per observation (in order), the applied action, the
    /// expert's label (required exactly when the dataset has `expert_action`) and the tick.
    /// Nothing is appended when a value does not fit.
    pub fn push_frame(
        &mut self,
        observations: &[FeatureValue<'_>],
        action: Action,
        expert_action: Option<Action>,
        frame_index: i64,
    ) -> Result<(), DatasetError> {
        if observations.len() != self.specs.len() {
            return Err(DatasetError::Invalid(format!(
                "a frame needs {} observations, got {}",
                self.specs.len(),
                observations.len()
            )));
        }
        for (spec, value) in self.specs.iter().zip(observations) {
            if value.dtype() != spec.dtype || value.len() != spec.elements() {
                return Err(DatasetError::Invalid(format!(
                    "observation `{}` is {} x {}, the dataset declares {} x {}",
                    spec.name,
                    value.len(),
                    value.dtype().name(),
                    spec.elements(),
                    spec.dtype.name()
                )));
            }
        }
        if expert_action.is_some() != self.expert_actions.is_some() {
            return Err(DatasetError::Invalid(if expert_action.is_some() {
                "an expert label was given but the dataset has no `expert_action`".into()
            } else {
                "the dataset has `expert_action` but the agent has no ExpertLabel".into()
            }));
        }
        for (column, value) in self.columns.iter_mut().zip(observations) {
            column.push(*value);
        }
        self.actions.push(action);
        if let (Some(labels), Some(label)) = (&mut self.expert_actions, expert_action) {
            labels.push(label);
        }
        self.frame_index.push(frame_index);
        Ok(())
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// True when there is no frame.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// The observation specs, in column order.
    pub fn specs(&self) -> &[FeatureSpec] {
        &self.specs
    }

    /// Every observation column, in spec order.
    pub fn columns(&self) -> &[FeatureColumn] {
        &self.columns
    }

    /// The column of the observation called `name`.
    pub fn column(&self, name: &str) -> Option<&FeatureColumn> {
        let i = self.specs.iter().position(|s| s.name == name)?;
        Some(&self.columns[i])
    }

    /// Frame `t` of the `u8` observation `name`; `None` if there is no such frame or feature.
    pub fn u8_frame(&self, name: &str, t: usize) -> Option<&[u8]> {
        let (spec, column) = self.feature(name)?;
        column.as_u8()?.get(t * spec.elements()..(t + 1) * spec.elements())
    }

    /// Frame `t` of the `f32` observation `name`; `None` if there is no such frame or feature.
    pub fn f32_frame(&self, name: &str, t: usize) -> Option<&[f32]> {
        let (spec, column) = self.feature(name)?;
        column.as_f32()?.get(t * spec.elements()..(t + 1) * spec.elements())
    }

    /// Frame `t` of the observation `name`, whatever its dtype (what a trainer feeds to
    /// `cavenav_policy::InputLayout::push`); `None` if there is no such frame or feature.
    pub fn value(&self, name: &str, t: usize) -> Option<FeatureValue<'_>> {
        let (spec, column) = self.feature(name)?;
        let range = t * spec.elements()..(t + 1) * spec.elements();
        match column {
            FeatureColumn::U8(v) => v.get(range).map(FeatureValue::U8),
            FeatureColumn::F32(v) => v.get(range).map(FeatureValue::F32),
        }
    }

    fn feature(&self, name: &str) -> Option<(&FeatureSpec, &FeatureColumn)> {
        let i = self.specs.iter().position(|s| s.name == name)?;
        Some((&self.specs[i], &self.columns[i]))
    }

    /// The applied action of each frame (the label the paper recorded).
    pub fn actions(&self) -> &[Action] {
        &self.actions
    }

    /// The expert's label of each frame, on DAgger data.
    pub fn expert_actions(&self) -> Option<&[Action]> {
        self.expert_actions.as_deref()
    }

    /// The label to learn at frame `t`: the expert's when there is one, else the applied action.
    pub fn target(&self, t: usize) -> Option<Action> {
        match &self.expert_actions {
            Some(labels) => labels.get(t).copied(),
            None => self.actions.get(t).copied(),
        }
    }

    /// Each frame's tick within its episode.
    pub fn frame_index(&self) -> &[i64] {
        &self.frame_index
    }

    /// Checks that these frames are what `info` describes.
    pub fn check_against(&self, info: &DatasetInfo) -> Result<(), DatasetError> {
        if self.specs != info.observations {
            return Err(DatasetError::Invalid("the frames' observations are not the dataset's".into()));
        }
        if self.expert_actions.is_some() != info.has_expert_labels() {
            return Err(DatasetError::Invalid("the frames' labels are not the dataset's".into()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cavenav_core::{ObservationFeatures, Preset};

    fn info() -> DatasetInfo {
        let preset = Preset::paper();
        DatasetInfo::from_features(&preset, &ObservationFeatures::builtin(&preset))
    }

    #[test]
    fn frames_append_and_slice_per_frame() {
        let mut frames = EpisodeFrames::new(&info());
        let image = vec![9u8; 64 * 64 * 3];
        for t in 0..3 {
            let lidar = vec![t as f32; 20];
            frames.push_frame(&[FeatureValue::U8(&image), FeatureValue::F32(&lidar)], Action::Left, None, t).unwrap();
        }
        assert_eq!(frames.len(), 3);
        assert_eq!(frames.f32_frame("lidar", 2).unwrap(), [2.0; 20]);
        assert_eq!(frames.u8_frame("camera", 1).unwrap().len(), 64 * 64 * 3);
        assert!(frames.f32_frame("lidar", 3).is_none());
        assert!(frames.u8_frame("lidar", 0).is_none(), "wrong dtype reads as None");
        assert_eq!(frames.value("lidar", 1), Some(FeatureValue::F32(&[1.0; 20])));
        assert_eq!(frames.value("camera", 0), Some(FeatureValue::U8(&image)));
        assert!(frames.value("lidar", 3).is_none() && frames.value("beacon", 0).is_none());
        assert_eq!(frames.target(0), Some(Action::Left));
        assert_eq!(frames.frame_index(), [0, 1, 2]);
    }

    #[test]
    fn a_bad_frame_appends_nothing() {
        let mut frames = EpisodeFrames::new(&info().with_expert_labels());
        let image = vec![0u8; 64 * 64 * 3];
        let lidar = vec![1.0f32; 20];
        let short = vec![1.0f32; 19];
        let ok = [FeatureValue::U8(&image), FeatureValue::F32(&lidar)];
        assert!(frames
            .push_frame(&[FeatureValue::U8(&image), FeatureValue::F32(&short)], Action::Forward, Some(Action::Left), 0)
            .is_err());
        assert!(frames.push_frame(&ok, Action::Forward, None, 0).unwrap_err().to_string().contains("ExpertLabel"));
        assert!(frames.push_frame(&ok[..1], Action::Forward, Some(Action::Left), 0).is_err());
        assert!(frames.is_empty() && frames.columns().iter().all(|c| c.elements() == 0));
        frames.push_frame(&ok, Action::Forward, Some(Action::Right), 0).unwrap();
        assert_eq!(frames.target(0), Some(Action::Right), "the expert's label is the target");
    }
}
